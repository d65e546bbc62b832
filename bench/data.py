"""Collecting, caching and loading datasets in the Minari format.

A dataset is one (env, variant, behaviour policy, episode count, episode length, seed); its
Minari id encodes all of them, so a second request with the same key loads from disk. The
per-step mode (and other int labels such as ``segment``) travel in the episode infos. Datasets
live under ``$MODEBENCH_DATA`` (default ``~/.cache/modebench/datasets``).

A parallel (multi-agent) env's dataset holds one Minari episode per agent per env episode
(``bench.rollout``), with the agent's index in the ``agent`` info and one agent's spaces as the
dataset's (the env is no gymnasium.Env, so Minari records no env spec).

A cached dataset that no longer reads (a truncated file, lost metadata) is moved aside to
``<name>.corrupt-<UTC time>`` beside it and collected again; ``repairs`` lists what this process
repaired. Each dataset has a lock file beside its folder, held while it is checked, read or
written, so concurrent processes (pool workers, xdist workers) collect a dataset once; a second
lock in the root serialises Minari's writes, which list and create the namespace folder unlocked.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import os
import shutil
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench import suite
from bench.episode import Episode
from bench.rollout import make_env, n_agents, rollout

DATA_ENV_VAR = "MODEBENCH_DATA"


def data_root() -> Path:
    root = Path(os.environ.get(DATA_ENV_VAR, Path.home() / ".cache" / "modebench" / "datasets"))
    root.mkdir(parents=True, exist_ok=True)
    return root


def _use_root() -> Path:
    # Minari reads its root from the environment on every call.
    root = data_root()
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    return root


@dataclass(frozen=True)
class DataRequest:
    """One dataset to collect: the cache key."""

    env: str
    variant: str
    n_episodes: int
    episode_steps: int
    seed: int

    @property
    def policy_name(self) -> str:
        return suite.envs().spec(self.env).behaviour_policy.rsplit(":", 1)[-1].replace("_", "")

    @property
    def dataset_id(self) -> str:
        return (f"modebench/{self.env}-{self.variant}-{self.policy_name}-n{self.n_episodes}"
                f"-t{self.episode_steps}-s{self.seed}-v0")


def _to_buffer(ep: Episode, index: int, seed: int):
    """Episode ``index`` of the dataset, reset with ``seed``."""
    from minari.data_collector.episode_buffer import EpisodeBuffer

    infos = {"mode": ep.modes.astype(np.int64), **{k: v.astype(np.int64) for k, v in ep.extra.items()}}
    return EpisodeBuffer(
        id=index,
        seed=seed,
        observations=ep.observations,
        actions=ep.actions,
        rewards=list(ep.rewards),
        terminations=list(ep.terminations),
        truncations=list(ep.truncations),
        infos=infos,
    )


def _from_minari(data, variant: str) -> Episode:
    infos = dict(data.infos)
    modes = infos.pop("mode")
    return Episode.from_arrays(data.observations, data.actions, data.rewards, data.terminations,
                               data.truncations, modes, variant, infos)


COMPLETE_MARKER = "modebench-complete"


def _dataset_dir(request: DataRequest) -> Path:
    return _use_root() / request.dataset_id


def is_cached(request: DataRequest) -> bool:
    # Minari writes metadata.json before the episodes, so only our marker, written after the
    # whole dataset, tells a complete dataset from one a killed run left half-written.
    return (_dataset_dir(request) / COMPLETE_MARKER).exists()


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive flock on ``path`` (created if absent) for the block."""
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file closes, or its process dies
        yield


def _write_lock() -> Path:
    return _use_root() / ".write.lock"


_repairs: list[dict[str, str]] = []


def repairs(requests: list[DataRequest] | None = None) -> list[dict[str, str]]:
    """The datasets this process found corrupt and collected again, oldest first, each as
    ``{"dataset": id, "moved_to": the old copy's folder, "error": what reading it raised}``;
    only those of ``requests`` when given."""
    ids = None if requests is None else {r.dataset_id for r in requests}
    return [dict(n) for n in _repairs if ids is None or n["dataset"] in ids]


def _read(request: DataRequest) -> list[Episode]:
    import minari

    dataset = minari.load_dataset(request.dataset_id)
    return [_from_minari(e, request.variant) for e in dataset.iterate_episodes()]


def _move_aside(request: DataRequest, target: Path, exc: Exception) -> None:
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    moved = target.with_name(f"{target.name}.corrupt-{stamp}")
    with _locked(_write_lock()):
        target.rename(moved)  # kept for inspection, never deleted
    error = (type(exc).__name__ + (f": {exc}" if str(exc) else "")).splitlines()[0]  # one line on stderr
    _repairs.append({"dataset": request.dataset_id, "moved_to": str(moved), "error": error})
    print(f"modebench: cached dataset {request.dataset_id} could not be read ({error}); moved it to {moved} "
          "and collecting it again", file=sys.stderr)


def collect(request: DataRequest) -> list[Episode]:
    """Load the dataset for this key, collecting and caching it first if absent or unreadable."""
    target = _dataset_dir(request)
    target.parent.mkdir(parents=True, exist_ok=True)
    with _locked(target.with_name(f"{target.name}.lock")):
        if (target / COMPLETE_MARKER).exists():
            try:
                return _read(request)
            except (TimeoutError, MemoryError):  # the run's time limit or memory, not the file's fault
                raise
            except Exception as exc:  # h5py's OSError, a missing or mangled metadata.json, ...
                _move_aside(request, target, exc)
        return _write(request, target)


def _write(request: DataRequest, target: Path) -> list[Episode]:
    """Roll out the request's episodes and save them as a Minari dataset at ``target``."""
    import minari

    episodes = rollout(request.env, request.variant, request.n_episodes, request.episode_steps, request.seed)
    env = make_env(request.env, request.variant, request.episode_steps)
    agents = n_agents(env)  # env episode i gave Episodes i * agents .. (i + 1) * agents - 1
    if suite.envs().spec(request.env).multi_agent:
        agent = env.possible_agents[0]
        spaces = {"observation_space": env.observation_space(agent), "action_space": env.action_space(agent)}
    else:
        spaces = {"env": env, "eval_env": env}
    try:
        # Minari lists the whole root and may create the namespace folder: one writer at a time.
        with _locked(_write_lock()), warnings.catch_warnings():
            if target.exists():  # a half-written dataset from an interrupted run
                shutil.rmtree(target)
            # Minari warns that a dataset without a gymnasium env has no env spec: so it is meant.
            warnings.filterwarnings("ignore", message="`eval_env` is set to None", category=UserWarning)
            warnings.filterwarnings("ignore", message="env_spec is None", category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id=request.dataset_id,
                buffer=[_to_buffer(ep, i, request.seed + i // agents) for i, ep in enumerate(episodes)],
                **spaces,
                algorithm_name=request.policy_name,
                author="ModeBench",
                author_email="modebench@localhost",
                code_permalink="https://example.invalid/modebench",
                description=f"ModeBench {request.env} variant {request.variant}, behaviour policy "
                f"{request.policy_name}; info['mode'] is the ground-truth mode at every step",
                data_format="hdf5",
            )
    finally:
        env.close()
    (target / COMPLETE_MARKER).touch()
    return episodes


def mode_shares(episodes: list[Episode], n_modes: int) -> np.ndarray:
    """(n_modes,) share of transitions in each ground-truth mode."""
    labels = np.concatenate([ep.transition_modes for ep in episodes])
    return np.bincount(labels, minlength=n_modes) / max(len(labels), 1)
