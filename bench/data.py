"""Collecting, caching and loading datasets in the Minari format.

A dataset is one (env, variant, behaviour policy, episode count, episode length, seed); its
Minari id encodes all of them, so a second request with the same key loads from disk. The
per-step mode (and other int labels such as ``segment``) travel in the episode infos. Datasets
live under ``$MODEBENCH_DATA`` (default ``~/.cache/modebench/datasets``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from bench.episode import Episode
from bench.rollout import make_env, rollout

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


def policy_name(env_id: str) -> str:
    from envs import ENVS

    return ENVS.spec(env_id).behaviour_policy.rsplit(":", 1)[-1].replace("_", "")


def dataset_id(env_id: str, variant: str, n_episodes: int, episode_steps: int, seed: int) -> str:
    return f"modebench/{env_id}-{variant}-{policy_name(env_id)}-n{n_episodes}-t{episode_steps}-s{seed}-v0"


def _to_buffer(ep: Episode, index: int, seed: int):
    from minari.data_collector.episode_buffer import EpisodeBuffer

    infos = {"mode": ep.modes.astype(np.int64), **{k: v.astype(np.int64) for k, v in ep.extra.items()}}
    return EpisodeBuffer(
        id=index,
        seed=seed + index,
        observations=ep.observations,
        actions=ep.actions,
        rewards=list(ep.rewards),
        terminations=list(ep.terminations),
        truncations=list(ep.truncations),
        infos=infos,
    )


def _from_minari(data, variant: str) -> Episode:
    infos = dict(data.infos)
    modes = np.asarray(infos.pop("mode"), dtype=np.int64)
    return Episode(
        observations=np.asarray(data.observations, dtype=np.float32),
        actions=np.asarray(data.actions, dtype=np.float32).reshape(len(data.actions), -1),
        rewards=np.asarray(data.rewards, dtype=np.float64),
        terminations=np.asarray(data.terminations, dtype=bool),
        truncations=np.asarray(data.truncations, dtype=bool),
        modes=modes,
        variant=variant,
        extra={k: np.asarray(v, dtype=np.int64) for k, v in infos.items()},
    )


COMPLETE_MARKER = "modebench-complete"


def _dataset_dir(env_id: str, variant: str, n_episodes: int, episode_steps: int, seed: int) -> tuple[str, Path]:
    did = dataset_id(env_id, variant, n_episodes, episode_steps, seed)
    return did, _use_root() / did


def is_cached(env_id: str, variant: str, n_episodes: int, episode_steps: int, seed: int) -> bool:
    # Minari writes metadata.json before the episodes, so only our marker, written after the
    # whole dataset, tells a complete dataset from one a killed run left half-written.
    return (_dataset_dir(env_id, variant, n_episodes, episode_steps, seed)[1] / COMPLETE_MARKER).exists()


def collect(env_id: str, variant: str, n_episodes: int, episode_steps: int, seed: int) -> list[Episode]:
    """Load the dataset for this key, collecting and caching it first if absent."""
    import minari

    did, target = _dataset_dir(env_id, variant, n_episodes, episode_steps, seed)
    if (target / COMPLETE_MARKER).exists():
        dataset = minari.load_dataset(did)
        return [_from_minari(e, variant) for e in dataset.iterate_episodes()]
    episodes = rollout(env_id, variant, n_episodes, episode_steps, seed)
    env = make_env(env_id, variant, episode_steps)
    if target.exists():  # a half-written dataset from an interrupted run
        shutil.rmtree(target)
    try:
        minari.create_dataset_from_buffers(
            dataset_id=did,
            buffer=[_to_buffer(ep, i, seed) for i, ep in enumerate(episodes)],
            env=env,
            eval_env=env,
            algorithm_name=policy_name(env_id),
            author="ModeBench",
            author_email="modebench@localhost",
            code_permalink="https://example.invalid/modebench",
            description=f"ModeBench {env_id} variant {variant}, behaviour policy {policy_name(env_id)}; "
            "info['mode'] is the ground-truth mode at every step",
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
