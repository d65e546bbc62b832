"""bench tune: search spaces, development seeds only, resumable studies, best values into the YAML."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest
import yaml

from bench import records, suite, tune
from bench.cli import main
from bench.hparams import method_class, resolve, signature_defaults


@pytest.fixture
def hmm_yaml(tmp_path, monkeypatch):
    """hmm's spec pointing at a scratch copy of its YAML (tests never edit the shipped one)."""
    spec = suite.methods().spec("hmm")
    copy = tmp_path / "hmm.yaml"
    shutil.copy(spec.hparams_file, copy)
    monkeypatch.setitem(suite.methods()._specs, "hmm", dataclasses.replace(spec, hparams_file=str(copy)))
    return copy


def test_evaluation_seeds_are_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="development seeds >= 1000"):
        tune.check_dev_seeds([1000, 4])
    assert main(["tune", "--method", "hmm", "--env", "toy-switching", "--trials", "1", "--seed", "3",
                 "--studies", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "development seeds" in err and not list(tmp_path.iterdir())


def test_a_bad_search_space_is_one_clear_error(hmm_yaml):
    table = yaml.safe_load(hmm_yaml.read_text())
    for bad, message in (({"n_itr": {"type": "int", "low": 1, "high": 3}}, "no such hyperparameter"),
                         ({"n_iter": {"type": "integer", "low": 1, "high": 3}}, "type must be"),
                         ({"n_iter": {"type": "int", "low": 3, "high": 3}}, "low < high"),
                         ({"covariance_type": {"type": "categorical"}}, "needs choices")):
        hmm_yaml.write_text(yaml.safe_dump({**table, "search_space": bad}))
        with pytest.raises(ValueError, match=message):
            tune.search_space("hmm")
    hmm_yaml.write_text(yaml.safe_dump({k: v for k, v in table.items() if k != "search_space"}))
    with pytest.raises(ValueError, match="declares no search_space"):
        tune.search_space("hmm")
    with pytest.raises(ValueError, match="declares no search_space"):
        tune.search_space("oracle")  # no YAML at all


def test_an_env_entry_replaces_distributions_on_that_env_only(tmp_path, hmm_yaml):
    table = yaml.safe_load(hmm_yaml.read_text())
    narrow = {"type": "int", "low": 2, "high": 3}
    hmm_yaml.write_text(yaml.safe_dump({**table, "search_space_by_env": {"toy-switching": {"n_iter": narrow}}}))
    wide = tune.search_space("hmm")
    assert wide["n_iter"] != narrow and tune.search_space("hmm", "pointmass") == wide
    assert tune.search_space("hmm", "toy-switching") == {**wide, "n_iter": narrow}
    result = tune.tune("hmm", "toy-switching", 2, "smoke", (1000, 1001), tmp_path / "runs", tmp_path / "studies")
    assert 2 <= result.best_params["n_iter"] <= 3  # the study searched the env's space
    for bad, message in (({"no-such-env": {"n_iter": narrow}}, "no such env"),
                         ({"toy-switching": {"n_itr": narrow}}, "no such hyperparameter")):
        hmm_yaml.write_text(yaml.safe_dump({**table, "search_space_by_env": bad}))
        with pytest.raises(ValueError, match=message):
            tune.search_space("hmm")


def test_study_resumes_reuses_runs_and_writes_the_best_into_the_yaml(tmp_path, hmm_yaml):
    results, studies = tmp_path / "runs", tmp_path / "studies"
    lines = []
    first = tune.tune("hmm", "toy-switching", 2, "smoke", (1000, 1001), results, studies, progress=lines.append)
    assert first.n_trials == 2 and len(lines) == 2 and first.path.exists()
    # Trial 0 is the configuration hmm runs with now, so the study's best is never below it.
    current = tune.current_values("hmm", "toy-switching", tune.search_space("hmm"))
    assert current == {k: resolve("hmm", "toy-switching")[k] for k in tune.search_space("hmm")}
    assert lines[0].endswith(json.dumps(current))
    runs = records.load(results)
    assert {r.seed for r in runs} == {1000, 1001} and all(r.status == "ok" for r in runs)
    by_trial: dict[str, list[float]] = {}  # a trial's objective: the mean over its dev seeds
    for r in runs:
        by_trial.setdefault(json.dumps(r.params, sort_keys=True), []).append(r.metrics["levenshtein_accuracy"])
    assert first.best_value == max(sum(v) / len(v) for v in by_trial.values())
    assert set(first.best_params) == set(tune.search_space("hmm"))
    # Resuming to 3 trials runs exactly one more; the first two come from the journal.
    second = tune.tune("hmm", "toy-switching", 3, "smoke", (1000, 1001), results, studies, progress=lines.append)
    assert second.n_trials == 3 and len(lines) == 3 and second.best_value >= first.best_value
    # Asking for no more trials than the study holds runs nothing and leaves its journal as it was.
    journal = second.path.read_bytes()
    again = tune.tune("hmm", "toy-switching", 3, "smoke", (1000, 1001), results, studies, progress=lines.append)
    assert again.best_params == second.best_params and len(lines) == 3
    assert second.path.read_bytes() == journal
    with pytest.raises(ValueError, match="other seeds"):
        tune.tune("hmm", "toy-switching", 4, "smoke", (1000, 1002), results, studies)

    before = hmm_yaml.read_text()
    tune.write_best(second)
    text = hmm_yaml.read_text()
    assert text.startswith(before.split("\n", 1)[0])  # the file's comments stay
    assert "# Positions and the goal vector carry no dynamics" in text
    assert text.count("bench tune: study hmm-toy-switching-smoke.journal, 3 trials") == 1
    params, code = resolve("hmm", "toy-switching"), signature_defaults(method_class("hmm"))
    written = yaml.safe_load(text)["toy-switching"] or {}
    for key, value in second.best_params.items():
        assert params[key] == value and written.get(key, code[key]) == value
        assert key not in written or value != code[key]  # only what differs from the code
    # Writing again replaces the tuned block instead of adding a second one.
    tune.write_best(dataclasses.replace(second, n_trials=9, best_params={**second.best_params, "n_iter": 33}))
    again = yaml.safe_load(hmm_yaml.read_text())
    # (other envs' tuned blocks, as the shipped YAML's, stay)
    assert hmm_yaml.read_text().count("bench tune:") == before.count("bench tune:") + 1
    assert again["toy-switching"]["n_iter"] == 33
    assert again["pointmass"] == yaml.safe_load(before)["pointmass"]


def test_the_yaml_gets_only_what_differs_from_what_the_env_inherits(tmp_path, hmm_yaml):
    # A YAML default entry that moves a key: the env must restate the code's value to put it back,
    # and the YAML default's own value is inherited, so it is left out.
    table = yaml.safe_load(hmm_yaml.read_text())
    hmm_yaml.write_text(yaml.safe_dump({**table, "default": {"n_iter": 77, "n_restarts": 4}}))
    code = signature_defaults(method_class("hmm"))
    result = tune.StudyResult("hmm", "toy-switching", "smoke", 3, (1000, 1001), 0.5,
                              {"n_iter": code["n_iter"], "n_restarts": 4}, tmp_path / "s.journal")
    tune.write_best(result)
    assert yaml.safe_load(hmm_yaml.read_text())["toy-switching"] == {"n_iter": code["n_iter"]}
    assert {k: resolve("hmm", "toy-switching")[k] for k in result.best_params} == result.best_params


def test_cli_tune_reports_the_best_and_no_write_leaves_the_yaml(tmp_path, hmm_yaml, capsys):
    before = hmm_yaml.read_text()
    assert main(["tune", "--method", "hmm", "--env", "toy-switching", "--trials", "1", "--profile", "smoke",
                 "--seed", "1000", "--seed", "1001", "--no-write", "--studies", str(tmp_path / "s"),
                 "--results", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "hmm toy-switching trial 0" in out and "best levenshtein_accuracy" in out and "not written" in out
    assert hmm_yaml.read_text() == before and (tmp_path / "s" / "hmm-toy-switching-smoke.journal").exists()


def test_the_first_trial_leaves_values_outside_the_space_to_the_sampler(hmm_yaml):
    table = yaml.safe_load(hmm_yaml.read_text())
    hmm_yaml.write_text(yaml.safe_dump({**table, "toy-switching": {"n_iter": 500, "covariance_type": "diag"}}))
    current = tune.current_values("hmm", "toy-switching", tune.search_space("hmm"))
    assert "n_iter" not in current and current["covariance_type"] == "diag"
    assert not tune.in_space(True, {"type": "int", "low": 0, "high": 3})
    ints = {"type": "int", "low": 0, "high": 3}
    assert not tune.in_space(1.5, ints) and tune.in_space(2, ints)


def test_cli_writes_the_yaml_only_after_every_study_of_the_call(tmp_path, hmm_yaml, monkeypatch, capsys):
    """A YAML edited between two studies of one call would make the later trials' records dirty."""
    seen = []

    def fake(method, env, n_trials, profile, seeds, results, studies, progress=None, executor="local", workers=1,
             **confirmation):
        seen.append(hmm_yaml.read_text())
        return tune.StudyResult(method, env, profile, n_trials, tuple(seeds), 0.5, {"n_iter": 33},
                                tmp_path / f"{method}-{env}.journal")

    monkeypatch.setattr(tune, "tune", fake)
    before = hmm_yaml.read_text()
    assert main(["tune", "--method", "hmm", "--env", "toy-switching", "--env", "three-mode", "--trials", "2",
                 "--studies", str(tmp_path / "s"), "--results", str(tmp_path / "r")]) == 0
    assert seen == [before, before]
    written = yaml.safe_load(hmm_yaml.read_text())
    assert written["toy-switching"]["n_iter"] == written["three-mode"]["n_iter"] == 33
    assert capsys.readouterr().out.count("written to") == 2


def _trial_values(lines):
    return [json.loads(line.split(" ", 6)[-1]) for line in lines]


def test_a_resumed_study_proposes_new_values_and_finishes_a_cut_off_trial(tmp_path, hmm_yaml):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    results, studies = tmp_path / "runs", tmp_path / "studies"
    lines = []
    first = tune.tune("hmm", "toy-switching", 2, "smoke", (1000, 1001), results, studies, progress=lines.append)
    # Resumed in a new call, the sampler does not restart its stream: trial 2 is not trial 1 again.
    tune.tune("hmm", "toy-switching", 3, "smoke", (1000, 1001), results, studies, progress=lines.append)
    values = _trial_values(lines)
    assert len(values) == 3 and values[2] != values[1]
    # A trial cut off mid-way (the process killed) stays RUNNING in the journal; the next call
    # closes it as failed and runs its values first, so the budget counts finished trials only.
    storage = JournalStorage(JournalFileBackend(str(first.path)))
    study = optuna.load_study(study_name=first.path.stem, storage=storage)
    cut = tune.suggest(study.ask(), tune.search_space("hmm"))
    resumed = tune.tune("hmm", "toy-switching", 4, "smoke", (1000, 1001), results, studies, progress=lines.append)
    assert resumed.n_trials == 4 and _trial_values(lines)[3] == cut
    states = [t.state for t in optuna.load_study(study_name=first.path.stem, storage=storage).trials]
    assert states.count(optuna.trial.TrialState.FAIL) == 1 and optuna.trial.TrialState.RUNNING not in states


def test_a_trials_seeds_run_in_parallel_with_the_same_result(tmp_path, hmm_yaml, monkeypatch):
    # --workers 2 runs both seeds of a trial at once (one process each); the study must see the
    # same scores and record the same runs as the sequential study.
    from bench import executors

    seeds, calls, execute = (1000, 1001), [], executors.execute

    def counted(specs, executor="local", workers=None, block_size=None):
        calls.append((len(specs), workers))
        return execute(specs, executor, workers, block_size)

    serial = tune.tune("hmm", "toy-switching", 2, "smoke", seeds, tmp_path / "r1", tmp_path / "s1")
    monkeypatch.setattr(executors, "execute", counted)
    parallel = tune.tune("hmm", "toy-switching", 2, "smoke", seeds, tmp_path / "r2", tmp_path / "s2", workers=2)
    assert calls == [(2, 2), (2, 2)]  # one pool per trial, both seeds in it
    assert (parallel.best_value, parallel.best_params) == (serial.best_value, serial.best_params)

    def scores(folder):
        return {r.run_id: r.metrics[tune.OBJECTIVE] for r in records.load(folder)}

    assert scores(tmp_path / "r2") == scores(tmp_path / "r1") and len(scores(tmp_path / "r2")) == 4
    assert {r.seed for r in records.load(tmp_path / "r2")} == set(seeds)


def test_studies_of_other_envs_propose_other_trials_and_tpe_starts_within_the_budget():
    """Seeded from its own name, each study draws its own proposals (a shared seed made every
    study the same fixed sweep), and a third of a small budget is random start-up, the rest TPE."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = {"x": {"type": "float", "low": 0.0, "high": 1.0}, "k": {"type": "int", "low": 1, "high": 9}}
    proposals = {}
    for name in ("hmm-pointmass-quick", "hmm-lidar-racing-quick"):
        study = optuna.create_study(direction="maximize", sampler=tune.make_sampler(name, 6, 0))
        study.enqueue_trial({"x": 0.5, "k": 3})  # trial 0: the current configuration, as tune() does
        study.optimize(lambda t: -abs(tune.suggest(t, space)["x"] - 0.3), n_trials=6)
        proposals[name] = [t.params for t in study.trials[1:]]
        assert study.sampler._n_startup_trials == tune.startup_trials(6) == 2
    first, second = proposals.values()
    assert all(a != b for a, b in zip(first, second))
    assert tune.sampler_seed("a", 0) != tune.sampler_seed("a", 3)  # a resumed study does not replay
    assert tune.startup_trials(1) == 1 and tune.startup_trials(12) == 4


def test_a_study_needs_two_development_seeds(tmp_path, capsys):
    with pytest.raises(ValueError, match="at least 2 distinct development seeds"):
        tune.check_dev_seeds([1000, 1000])
    assert main(["tune", "--method", "hmm", "--env", "toy-switching", "--trials", "1", "--dev-seeds", "1",
                 "--studies", str(tmp_path)]) == 2
    assert "--dev-seeds must be at least 2" in capsys.readouterr().err


def test_the_yaml_comment_names_a_journal_inside_the_checkout_by_its_path(tmp_path):
    """Two studies of one method and env can live in two folders of records/tune: the comment says which."""
    inside = tune.SOURCE_ROOT / "records" / "tune" / "v2" / "hmm-pointmass-quick.journal"
    assert tune._shown(inside) == "records/tune/v2/hmm-pointmass-quick.journal"
    assert tune._shown(tmp_path / "hmm-pointmass-quick.journal") == "hmm-pointmass-quick.journal"


def test_confirm_candidates_are_the_best_distinct_trials_and_trial_0():
    from types import SimpleNamespace as T

    trials = [T(number=0, value=0.5, params={"a": 0}), T(number=1, value=0.9, params={"a": 1}),
              T(number=2, value=0.9, params={"a": 1}), T(number=3, value=0.8, params={"a": 3}),
              T(number=4, value=0.7, params={"a": 4})]
    assert [t.number for t in tune.confirm_candidates(trials, 2)] == [0, 1, 3]  # trial 2 repeats trial 1
    assert [t.number for t in tune.confirm_candidates(trials[:2], 3)] == [0, 1]
    assert tune.confirm_seeds_after((1000, 1001), 3) == (1002, 1003, 1004)


def test_the_confirmation_keeps_the_best_mean_over_every_seed(tmp_path, hmm_yaml, monkeypatch):
    """The study's best on its two seeds is partly luck: re-scored on three more, another trial can
    lead, and the confirmation keeps it (the YAML and the comment say which)."""
    calls = []

    def fake_score(method, env, profile, seeds, values, results, executor="local", workers=1):
        calls.append((tuple(seeds), values["n_iter"]))
        lucky = values["n_iter"] % 7 / 7  # the study's seeds favour one pattern, the others another
        return (lucky if seeds == (1000, 1001) else 1 - lucky), []

    monkeypatch.setattr(tune, "_score", fake_score)
    lines = []
    result = tune.tune("hmm", "toy-switching", 5, "smoke", (1000, 1001), tmp_path / "r", tmp_path / "s",
                       progress=lines.append, confirm=2)
    study_runs = [n for seeds, n in calls if seeds == (1000, 1001)]
    rescored = [n for seeds, n in calls if seeds == (1002, 1003, 1004)]
    ranked = sorted(range(5), key=lambda i: (-(study_runs[i] % 7), i))
    assert len(study_runs) == 5 and set(rescored) == {study_runs[i] for i in (*ranked[:2], 0)}  # 2 best, trial 0
    means = {n: (2 * (n % 7 / 7) + 3 * (1 - n % 7 / 7)) / 5 for n in rescored}
    assert result.best_params["n_iter"] == max(means, key=means.get) != max(study_runs, key=lambda n: n % 7)
    assert result.best_value == max(n % 7 / 7 for n in study_runs)  # the study's own best, as before
    assert dict(result.confirmed)[result.chosen_trial] == pytest.approx(max(means.values()))
    assert "kept trial" in result.comment() and "dev seeds 1002, 1003, 1004" in result.comment()
    assert sum("confirm trial" in line for line in lines) == len(rescored)
    unconfirmed = tune.tune("hmm", "toy-switching", 5, "smoke", (1000, 1001), tmp_path / "r", tmp_path / "s")
    assert unconfirmed.best_params["n_iter"] == max(study_runs, key=lambda n: n % 7 / 7)
    assert "kept trial" not in unconfirmed.comment()


def test_a_current_configuration_outside_the_space_is_confirmed_and_kept_unless_beaten(tmp_path, hmm_yaml,
                                                                                        monkeypatch):
    """An env's entry can narrow the space past what the method runs with (hmm's n_iter 100 outside
    20-30): trial 0 then samples n_iter and is not the current configuration, so the confirmation
    scores that too and keeps it unless a trial beats it over every seed."""
    table = yaml.safe_load(hmm_yaml.read_text())
    narrow = {"n_iter": {"type": "int", "low": 20, "high": 30}}
    hmm_yaml.write_text(yaml.safe_dump({**table, "search_space_by_env": {"toy-switching": narrow}}))
    assert tune.outside_space("hmm", "toy-switching", tune.search_space("hmm", "toy-switching")) == {"n_iter": 100}
    current_score = {"value": 0.95}
    scored = []

    def fake_score(method, env, profile, seeds, values, results, executor="local", workers=1):
        scored.append((tuple(seeds), values["n_iter"]))
        return (current_score["value"] if values["n_iter"] == 100 else values["n_iter"] / 100), []

    monkeypatch.setattr(tune, "_score", fake_score)
    lines = []
    result = tune.tune("hmm", "toy-switching", 3, "smoke", (1000, 1001), tmp_path / "r", tmp_path / "s",
                       progress=lines.append, confirm=1)
    assert ((1000, 1001, 1002, 1003, 1004), 100) in scored and result.chosen_trial == tune.CURRENT
    assert result.best_params["n_iter"] == 100 and result.best_value <= 0.30  # the study's own best, as before
    assert "kept the current configuration" in result.comment() and "outside the search space" in lines[0]
    tune.write_best(result)
    assert resolve("hmm", "toy-switching")["n_iter"] == 100
    current_score["value"] = 0.1  # now the study's trials beat it: one of them is kept
    beaten = tune.tune("hmm", "toy-switching", 3, "smoke", (1000, 1001), tmp_path / "r", tmp_path / "s", confirm=1)
    assert beaten.chosen_trial != tune.CURRENT and 20 <= beaten.best_params["n_iter"] <= 30
    assert dict(beaten.confirmed)[tune.CURRENT] == 0.1


def test_confirmation_seeds_are_checked_before_any_trial(tmp_path, capsys):
    for bad, message in ((["--confirm", "2", "--confirm-seed", "1001", "--confirm-seed", "1002"], "must differ"),
                         (["--confirm", "2", "--confirm-seed", "5", "--confirm-seed", "1002"], "development seeds"),
                         (["--confirm-seed", "1002"], "needs --confirm"),
                         (["--confirm", "-1"], "at least 0")):
        assert main(["tune", "--method", "hmm", "--env", "toy-switching", "--trials", "1", "--studies",
                     str(tmp_path), *bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    assert not list(tmp_path.iterdir())


def test_only_fits_bounded_by_wall_clock_time_depend_on_the_machines_speed():
    assert tune.time_bounded("slds", "cheetah-terrain", "quick")  # max_fit_seconds in its YAML
    assert not tune.time_bounded("rslds", "cheetah-terrain", "quick")  # bounded by iterations
    assert not tune.time_bounded("hmm", "cheetah-terrain", "quick")


def test_a_time_bounded_study_resumes_only_on_a_machine_of_its_speed(tmp_path, hmm_yaml, monkeypatch, capsys):
    from bench import provenance

    studies, results = tmp_path / "studies", tmp_path / "runs"
    monkeypatch.setattr(tune, "time_bounded", lambda method, env, profile: True)
    probe = {"ms": 10.0}
    monkeypatch.setattr(provenance, "speed_probe_ms", lambda: probe["ms"])
    args = ["tune", "--method", "hmm", "--env", "toy-switching", "--profile", "smoke", "--no-write",
            "--studies", str(studies), "--results", str(results)]
    assert main([*args, "--trials", "1"]) == 0
    first = tune.study_path(studies, "hmm", "toy-switching", "smoke")
    journal = first.read_bytes()
    capsys.readouterr()
    probe["ms"] = 40.0  # four times slower: refused before any trial, one line, the journal as it was
    assert main([*args, "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "4.00x slower" in err and "--any-speed" in err
    assert first.read_bytes() == journal
    with pytest.raises(ValueError, match="4.00x slower"):  # the API refuses as the CLI does
        tune.tune("hmm", "toy-switching", 2, "smoke", (1000, 1001), results, studies)
    assert main([*args, "--trials", "2", "--any-speed"]) == 0
    probe["ms"] = 16.0  # within the tolerance: the same machine, busier
    assert main([*args, "--trials", "3"]) == 0
    probe["ms"] = 4.0  # faster counts as another machine too
    assert main([*args, "--trials", "4"]) == 2 and "2.50x faster" in capsys.readouterr().err
    # the reference stays the first machine's, whatever ran since
    with pytest.raises(ValueError, match="speed probe 4.0 ms vs 10.0 ms"):
        tune.precheck_speed("hmm", "toy-switching", "smoke", studies)
