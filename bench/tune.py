"""``bench tune``: Optuna search over a method's declared hyperparameters, on development seeds.

A method's YAML declares what may be tuned in a ``search_space`` section (one per method, the
same for every env unless a ``search_space_by_env`` entry replaces some of its distributions on
one env, where part of the space is out of reach there, e.g. dearer than the profile's time limit)::

    search_space:
      z_dim: {type: int, low: 1, high: 4}
      beta: {type: float, low: 1.0e-4, high: 1.0e-1, log: true}
      decode: {type: categorical, choices: [viterbi, segment]}
    search_space_by_env:
      lidar-racing:
        z_dim: {type: int, low: 1, high: 2}

A trial runs the method with the suggested values on every development seed (``DEV_SEEDS``,
1000 and up, disjoint from the evaluation seeds 0..n-1 of every profile) and scores the mean
Levenshtein accuracy. A new study's first trial is the configuration the method runs with now
(its YAML and code defaults, where they lie in the space), so with a small budget the study's
best is never below the untuned configuration on the same seeds. Fairness is by construction:
``--trials N`` is the study's total of finished trials, the same for every method tuned on an env
(``bench tune --method a --method b`` gives each the same N and seeds). The study lives in an
Optuna journal file (``<studies>/<method>-<env>-<profile>.journal``), so a second call with a
larger N resumes it; its runs are ordinary records (``--results``), so a trial already run is
read back, not re-run. Trials run one after another, as TPE's proposals learn from the trials
before; ``workers`` runs a trial's seeds in parallel through an executor (``bench run``'s).
The best values are written into the method's YAML under the env, with a comment naming the
study (trials, seeds, best value); values equal to the code's defaults are dropped there, as
the YAMLs hold only what differs.

Two dev seeds score a trial noisily (a seed's accuracy spreads by 0.05-0.10 on the paper's envs),
so the study's best is partly the luckiest draw. ``confirm=K`` re-scores the K best trials and
trial 0 on further dev seeds (``confirm_seeds``, by default the next ones up) and keeps the one
of best mean over all its seeds: the study still proposes, the confirmation chooses. Where some of
the current configuration lies outside the space (an env's entry narrowed it), trial 0 samples
those values and is not the current configuration: the confirmation then scores the current
configuration too, on every seed, and keeps it unless a trial beats it (``CURRENT``).

A method whose fits stop at a wall-clock budget (``max_fit_seconds``: slds and arhmm) scores a
configuration by what that time buys, so a study resumed on a machine of another speed scores its
later trials by another budget. Such a study keeps the speed probe of the machine it first ran on
(``provenance.speed_probe_ms``) and refuses to resume where the probe differs by more than
``SPEED_TOLERANCE`` (``allow_other_speed`` overrides).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from bench import suite
from bench.hparams import HParamError, method_class, resolve, signature_defaults
from bench.paths import SOURCE_ROOT

SEARCH_SPACE = "search_space"  # the YAML section; never an env id
SEARCH_SPACE_BY_ENV = "search_space_by_env"  # env id -> distributions that replace the method-wide ones there
DEV_SEED_START = 1000
DEV_SEEDS = (1000, 1001)
MIN_DEV_SEEDS = 2  # a trial's objective is a mean over at least this many seeds
CONFIRM_SEEDS = 3  # the confirmation's default seeds: this many above the study's
OBJECTIVE = "levenshtein_accuracy"
TYPES = ("int", "float", "categorical")
SPEED_ATTR = "speed_probe_ms"  # the study's user attribute: the probe of the machine it first ran on
# Box speeds within this factor count as the same machine: on one 2-core box the probe read 10.5-15.8 ms
# (idle, loaded, two processes started together), and the box of 2026-12-24 ran the same rslds fit at a
# quarter of an earlier box's pace (methods/NOTES-ssm.md).
SPEED_TOLERANCE = 2.0
CURRENT = -1  # in a confirmation, the current configuration where it is not trial 0's (module doc)


@dataclass(frozen=True)
class StudyResult:
    method: str
    env: str
    profile: str
    n_trials: int
    seeds: tuple[int, ...]
    best_value: float
    best_params: dict[str, Any]
    path: Path
    # The confirmation (``confirm``): its seeds, each candidate's (trial number, mean over every
    # seed), and the trial kept; empty when the study's best was taken as it stands.
    confirm_seeds: tuple[int, ...] = ()
    confirmed: tuple[tuple[int, float], ...] = ()
    chosen_trial: int | None = None

    def comment(self) -> str:
        seeds = ", ".join(map(str, self.seeds))
        text = (f"bench tune: study {_shown(self.path)}, {self.n_trials} trials, {self.profile} profile, "
                f"dev seeds {seeds}, best mean {OBJECTIVE} {self.best_value:.4f}")
        if self.confirm_seeds:
            kept = dict(self.confirmed)[self.chosen_trial]
            trials = ", ".join(str(n) for n, _ in self.confirmed if n != CURRENT)
            current = " and the current configuration" if CURRENT in dict(self.confirmed) else ""
            text += (f"; confirmed on dev seeds {', '.join(map(str, self.confirm_seeds))}: trials {trials}"
                     f"{current}, kept {self.kept()} (mean over {len(self.seeds) + len(self.confirm_seeds)} "
                     f"seeds {kept:.4f})")
        return text

    def kept(self) -> str:
        return "the current configuration" if self.chosen_trial == CURRENT else f"trial {self.chosen_trial}"


def _shown(path: Path) -> str:
    """A journal's path as a YAML comment names it: from the checkout's root where it lies inside
    (two studies of one method and env can live in two folders), else its file name."""
    try:
        return path.resolve().relative_to(SOURCE_ROOT).as_posix()
    except ValueError:
        return path.name


def check_dev_seeds(seeds: list[int] | tuple[int, ...]) -> None:
    if len(set(seeds)) < MIN_DEV_SEEDS:
        raise ValueError(f"a study's objective is a mean over at least {MIN_DEV_SEEDS} distinct development "
                         f"seeds; got {len(set(seeds))}")
    low = [s for s in seeds if s < DEV_SEED_START]
    if low:
        raise ValueError(f"tuning seeds must be development seeds >= {DEV_SEED_START} (disjoint from the "
                         f"evaluation seeds); got {low[0]}")


def search_space(method_id: str, env_id: str | None = None) -> dict[str, dict[str, Any]]:
    """The method's declared search space, validated against its hyperparameters; on ``env_id``,
    with the distributions its ``search_space_by_env`` entry replaces (a region of the space an env
    cannot afford, e.g. a fit dearer there than the profile's time limit)."""
    path = suite.methods().spec(method_id).hparams_file
    table = yaml.safe_load(Path(path).read_text()) or {} if path else {}
    space = table.get(SEARCH_SPACE) or {}
    if not space:
        raise ValueError(f"method {method_id!r} declares no {SEARCH_SPACE} in its YAML; nothing to tune")
    by_env = table.get(SEARCH_SPACE_BY_ENV) or {}
    for env in by_env:
        if env not in suite.envs():
            raise HParamError(f"{method_id} {SEARCH_SPACE_BY_ENV}.{env}: no such env")
        _check_space(method_id, f"{SEARCH_SPACE_BY_ENV}.{env}", by_env[env] or {})
    _check_space(method_id, SEARCH_SPACE, space)
    return {**space, **(by_env.get(env_id) or {})} if env_id else space


def _check_space(method_id: str, section: str, space: dict[str, Any]) -> None:
    known = signature_defaults(method_class(method_id))
    for name, dist in space.items():
        where = f"{method_id} {section}.{name}"
        if name not in known:
            raise HParamError(f"{where}: no such hyperparameter")
        kind = (dist or {}).get("type")
        if kind not in TYPES:
            raise HParamError(f"{where}: type must be one of {', '.join(TYPES)}")
        if kind == "categorical" and not dist.get("choices"):
            raise HParamError(f"{where}: categorical needs choices")
        if kind != "categorical" and not dist.get("low", 0) < dist.get("high", 0):
            raise HParamError(f"{where}: needs low < high")


def suggest(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """One Optuna suggestion per declared hyperparameter."""
    values = {}
    for name, dist in space.items():
        if dist["type"] == "int":
            values[name] = trial.suggest_int(name, int(dist["low"]), int(dist["high"]), log=bool(dist.get("log")))
        elif dist["type"] == "float":
            values[name] = trial.suggest_float(name, float(dist["low"]), float(dist["high"]),
                                               log=bool(dist.get("log")))
        else:
            values[name] = trial.suggest_categorical(name, list(dist["choices"]))
    return values


def in_space(value: Any, dist: dict[str, Any]) -> bool:
    if dist["type"] == "categorical":
        return value in dist["choices"]
    kind = int if dist["type"] == "int" else float
    return isinstance(value, (int, float)) and not isinstance(value, bool) and kind(value) == value \
        and dist["low"] <= value <= dist["high"]


def configuration(method: str, env: str, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The values the method now runs with on the env (YAML and code defaults) of the space's keys."""
    params = resolve(method, env)
    return {k: params.get(k) for k in space}


def current_values(method: str, env: str, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The current values that lie in the space; a key outside it is left for the sampler."""
    return {k: v for k, v in configuration(method, env, space).items() if in_space(v, space[k])}


def outside_space(method: str, env: str, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The current values that lie outside the space (trial 0 samples them, so it is not the
    current configuration)."""
    return {k: v for k, v in configuration(method, env, space).items() if not in_space(v, space[k])}


def sampler_seed(study_name: str, n_done: int) -> int:
    """The sampler's seed: from the study's own name, so studies of other methods, envs or profiles
    draw other proposals, and from the trials it holds, so a resumed study does not replay the
    first session's random stream."""
    digest = hashlib.sha256(f"{study_name}:{n_done}".encode()).hexdigest()
    return int(digest[:8], 16)


def startup_trials(n_trials: int) -> int:
    """TPE's random start-up trials for a study of ``n_trials``: a third of the budget (at least
    one), so a small study still spends most of its trials on TPE's proposals. Optuna's default
    of 10 would leave a 6-trial study a fixed random sweep."""
    return max(1, n_trials // 3)


def make_sampler(study_name: str, n_trials: int, n_done: int) -> Any:
    import optuna

    return optuna.samplers.TPESampler(seed=sampler_seed(study_name, n_done), n_startup_trials=startup_trials(n_trials))


def confirm_seeds_after(seeds: tuple[int, ...], n: int) -> tuple[int, ...]:
    """The ``n`` development seeds right above the study's: its confirmation's default."""
    return tuple(range(max(seeds) + 1, max(seeds) + 1 + n))


def check_confirm(confirm: int, seeds: tuple[int, ...], confirm_seeds: tuple[int, ...]) -> tuple[int, ...]:
    """The confirmation's seeds (none without ``confirm``), checked: dev seeds, none of the study's."""
    if confirm < 0:
        raise ValueError("--confirm must be at least 0")
    if confirm_seeds and not confirm:
        raise ValueError("--confirm-seed needs --confirm K")
    if not confirm:
        return ()
    confirm_seeds = confirm_seeds or confirm_seeds_after(seeds, CONFIRM_SEEDS)
    check_dev_seeds(confirm_seeds)
    if set(confirm_seeds) & set(seeds):
        raise ValueError(f"confirmation seeds must differ from the study's {list(seeds)}")
    return confirm_seeds


def confirm_candidates(trials: list[Any], k: int) -> list[Any]:
    """The ``k`` best finished trials of distinct values (ties: the earlier), and trial 0 (the
    configuration the method ran with) where it is not among them, in trial order."""
    ranked = sorted(trials, key=lambda t: (-t.value, t.number))
    picked: list[Any] = []
    for t in ranked:
        if len(picked) < k and all(t.params != p.params for p in picked):
            picked.append(t)
    first = next((t for t in trials if t.number == 0), None)
    if first is not None and all(first.params != p.params for p in picked):
        picked.append(first)
    return sorted(picked, key=lambda t: t.number)


def time_bounded(method: str, env: str, profile: str) -> bool:
    """Whether the method's fits on the env stop at a wall-clock budget (module doc)."""
    return resolve(method, env, profile=profile).get("max_fit_seconds") is not None


def check_speed(reference_ms: float | None, probe_ms: float, path: Path) -> None:
    """Refuse a machine whose speed probe is not within ``SPEED_TOLERANCE`` of the study's."""
    if reference_ms is None:
        return
    ratio = probe_ms / reference_ms
    if not 1.0 / SPEED_TOLERANCE <= ratio <= SPEED_TOLERANCE:
        pace = f"{ratio:.2f}x slower" if ratio > 1 else f"{1 / ratio:.2f}x faster"
        raise ValueError(f"this machine is {pace} than the one study {path} ran on (speed probe {probe_ms:.1f} ms "
                         f"vs {reference_ms:.1f} ms) and its fits stop at max_fit_seconds, so its trials would "
                         f"be scored with another budget; resume it on such a machine, or pass --any-speed")


def precheck_speed(method: str, env: str, profile: str, studies: str | Path) -> None:
    """``check_speed`` for a study on disk, before any study of a ``bench tune`` call runs."""
    path = study_path(studies, method, env, profile)
    if not path.exists() or not time_bounded(method, env, profile):
        return
    from bench import provenance

    study = open_study(path, create=False)
    if study is not None:
        check_speed(study.user_attrs.get(SPEED_ATTR), provenance.speed_probe_ms(), path)


def open_study(path: Path, create: bool = True) -> Any:
    """The journal's study; where it holds none, a new one (``create``) or None. Loading an existing
    study writes nothing (create_study(load_if_exists=True) appends a record to the journal each
    time), so reading a committed study leaves its file as committed."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(path)))
    if path.stem in {s.study_name for s in storage.get_all_studies()}:
        return optuna.load_study(study_name=path.stem, storage=storage)
    return optuna.create_study(study_name=path.stem, storage=storage, direction="maximize") if create else None


def study_path(studies_dir: str | Path, method: str, env: str, profile: str) -> Path:
    return Path(studies_dir) / f"{method}-{env}-{profile}.journal"


def _score(method: str, env: str, profile: str, seeds: tuple[int, ...], values: dict[str, Any],
           results: Path, executor: str = "local", workers: int = 1) -> tuple[float, list[str]]:
    """Mean objective over the seeds (a failed run scores 0) and the run ids used. The seeds not
    yet recorded run through the executor (``workers`` of them at once), each recorded as it ends."""
    from bench.api import run_plan
    from bench.harness import make_specs

    specs = make_specs([method], [env], list(seeds), profile, {f"{method}.{k}": v for k, v in values.items()},
                       ["modes"])
    records = run_plan(specs, results, executor, workers)  # earlier ok records for the runs already done
    scores = [r.metrics.get(OBJECTIVE, 0.0) if r.status == "ok" else 0.0 for r in records]
    return sum(scores) / len(scores), [s.run_id for s in specs]


def tune(method: str, env: str, n_trials: int, profile: str = "quick", seeds: tuple[int, ...] = DEV_SEEDS,
         results: str | Path = "results/tune", studies: str | Path = "studies",
         progress: Callable[[str], None] | None = None, executor: str = "local", workers: int = 1,
         confirm: int = 0, confirm_seeds: tuple[int, ...] = (), allow_other_speed: bool = False) -> StudyResult:
    """Run (or resume) the study until it holds ``n_trials`` finished trials. Trials run one after
    another (each proposal learns from the last); ``workers`` > 1 runs a trial's seeds in parallel.
    ``confirm`` > 0 re-scores the best trials on ``confirm_seeds`` (default: the next 3 dev seeds)
    and keeps the best mean over all seeds; a study of time-bounded fits resumes only on a machine
    of its speed unless ``allow_other_speed`` (module doc)."""
    import optuna

    if n_trials < 1:
        raise ValueError("--trials must be at least 1")
    seeds = tuple(seeds)
    check_dev_seeds(seeds)
    confirm_seeds = check_confirm(confirm, seeds, tuple(confirm_seeds))
    suite.envs().spec(env)
    space = search_space(method, env)
    path = study_path(studies, method, env, profile)
    path.parent.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = open_study(path)
    _check_machine(study, path, method, env, profile, allow_other_speed)  # before anything is written
    # A trial still RUNNING at load time was cut off (one process runs a study): it is closed as
    # FAIL, out of the count, and its values are queued again, so the resumed study goes on where
    # it stopped and reads back the seeds that trial had finished (they are records).
    for stale in [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]:
        study.tell(stale.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(stale.params)
    study.sampler = make_sampler(path.stem, n_trials, len(study.trials))
    setup = {"seeds": list(seeds), "profile": profile, "objective": OBJECTIVE, "search_space": space}
    if study.user_attrs.get("setup", setup) != setup:
        raise ValueError(f"study {path} was run with other seeds, profile or search space; "
                         f"use another --studies folder")
    if "setup" not in study.user_attrs:
        study.set_user_attr("setup", setup)
    if not study.trials:  # trial 0 is the current configuration where it lies in the space (module doc)
        study.enqueue_trial(current_values(method, env, space))
    outside = outside_space(method, env, space)
    if outside and progress:
        progress(f"{method} {env}: the current configuration's {json.dumps(outside)} lie outside the search "
                 f"space, so trial 0 is not it" + ("; the confirmation scores it" if confirm else
                                                   "; --confirm K compares the study's best with it"))
    finished = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    results = Path(results)

    def objective(trial: Any) -> float:
        values = suggest(trial, space)
        value, run_ids = _score(method, env, profile, seeds, values, results, executor, workers)
        trial.set_user_attr("run_ids", run_ids)
        if progress:
            progress(f"{method} {env} trial {trial.number}: {OBJECTIVE} {value:.4f} {json.dumps(values)}")
        return value

    if n_trials > len(finished):
        study.optimize(objective, n_trials=n_trials - len(finished))
    finished = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = study.best_trial
    if not confirm:
        return StudyResult(method, env, profile, len(finished), seeds, float(best.value), dict(best.params), path)
    n_all = len(seeds) + len(confirm_seeds)
    confirmed = []
    for t in confirm_candidates(finished, confirm):
        extra, _ = _score(method, env, profile, confirm_seeds, dict(t.params), results, executor, workers)
        confirmed.append((t.number, (t.value * len(seeds) + extra * len(confirm_seeds)) / n_all))
        if progress:
            progress(f"{method} {env} confirm trial {t.number}: {OBJECTIVE} {extra:.4f} on "
                     f"{list(confirm_seeds)}, {confirmed[-1][1]:.4f} over {n_all} seeds")
    current = configuration(method, env, space)
    if outside:  # listed first, so a trial must beat it (max keeps the first of equals)
        value, _ = _score(method, env, profile, seeds + confirm_seeds, current, results, executor, workers)
        confirmed.insert(0, (CURRENT, value))
        if progress:
            progress(f"{method} {env} confirm the current configuration: {OBJECTIVE} {value:.4f} over {n_all} seeds")
    chosen = max(confirmed, key=lambda c: c[1])[0]  # max keeps the first of equals: the earlier trial
    kept = current if chosen == CURRENT else dict(next(t for t in finished if t.number == chosen).params)
    return StudyResult(method, env, profile, len(finished), seeds, float(best.value), kept, path,
                       confirm_seeds, tuple(confirmed), chosen)


def _check_machine(study: Any, path: Path, method: str, env: str, profile: str, allow_other_speed: bool) -> None:
    """The speed guard (module doc): the first machine to run a time-bounded study sets its probe."""
    if not time_bounded(method, env, profile):
        return
    from bench import provenance

    probe = provenance.speed_probe_ms()
    if not allow_other_speed:
        check_speed(study.user_attrs.get(SPEED_ATTR), probe, path)
    if SPEED_ATTR not in study.user_attrs:
        study.set_user_attr(SPEED_ATTR, probe)


def _dump(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=1000).strip().removesuffix("...").strip()


def write_best(result: StudyResult) -> Path:
    """Write the study's best values under the env in the method's YAML (text edit, so the file's
    comments stay): the env's earlier tuned block (its ``# bench tune:`` comment and keys) is
    replaced, other keys of the env stay, and values equal to what the env would inherit (the
    YAML's ``default`` entry over the code's defaults) are dropped."""
    spec = suite.methods().spec(result.method)
    if spec.hparams_file is None:
        raise ValueError(f"method {result.method!r} has no hyperparameter YAML to write into")
    path = Path(spec.hparams_file)
    defaults = signature_defaults(method_class(result.method))
    shipped = path.read_text()
    inherited = {**defaults, **((yaml.safe_load(shipped) or {}).get("default") or {})}
    values = {k: v for k, v in result.best_params.items() if k not in inherited or inherited[k] != v}
    lines = shipped.splitlines()
    block = [f"  # {result.comment()}"] + [f"  {k}: {_dump(v)}" for k, v in sorted(values.items())]
    header = f"{result.env}:"
    if header not in lines:
        lines += [header, *block] if values else [header, f"  # {result.comment()} (the values the env inherits)"]
    else:
        start = lines.index(header) + 1
        end = next((i for i in range(start, len(lines)) if lines[i] and not lines[i].startswith(" ")), len(lines))
        tuned = set(result.best_params)

        def kept(line: str) -> bool:  # drop the earlier tuned block: its comment and the tuned keys
            key = re.match(r"  (\w+):", line)
            return not line.startswith("  # bench tune:") and not (key and key.group(1) in tuned)

        lines[start:end] = block + [ln for ln in lines[start:end] if kept(ln)]
    text = "\n".join(lines) + "\n"
    yaml.safe_load(text)  # never write a file that does not parse
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
