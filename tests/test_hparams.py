from __future__ import annotations

import inspect

import pytest
import yaml

from bench import hparams, suite
from bench.hparams import (
    HParamError,
    canonical,
    method_class,
    parse_overrides,
    resolve,
    run_params,
    settings,
    signature_defaults,
    split_overrides,
)
from bench.specs import MethodSpec
from bench.tune import SEARCH_SPACE, SEARCH_SPACE_BY_ENV, search_space

LAYERS = """
default:
  n_iter: 11        # beats the code default (100)
  tol: 0.5          # beaten by the env entry
  n_restarts: 7     # beaten by the env entry and by --set
pointmass:
  tol: 0.25
  n_restarts: 8
toy-switching:
  covariance_type: diag
"""


@pytest.fixture
def layered(tmp_path, monkeypatch):
    """A method ``layered`` (HMMModes' code) whose hyperparameter YAML is a temporary file."""
    path = tmp_path / "layered.yaml"
    path.write_text(LAYERS)
    spec = MethodSpec("layered", "methods.hmm:HMMModes", hparams_file=str(path))
    monkeypatch.setitem(suite.methods()._specs, "layered", spec)
    return path


def test_layers_resolve_code_default_then_yaml_default_then_env_entry_then_set(layered):
    params = resolve("layered", "pointmass", {"n_restarts": 9})
    assert params["covariance_type"] == "full"  # code default: no layer names it for pointmass
    assert params["n_iter"] == 11  # YAML default over the code's 100
    assert params["tol"] == 0.25  # YAML env entry over YAML default
    assert params["n_restarts"] == 9  # --set over everything
    assert "seed" not in params
    # Without --set the env entry shows; another env sees only the default layer and its own entry.
    assert resolve("layered", "pointmass")["n_restarts"] == 8
    other = resolve("layered", "salamander")
    assert (other["tol"], other["n_restarts"], other["covariance_type"]) == (0.5, 7, "full")
    assert resolve("layered", "toy-switching")["covariance_type"] == "diag"


def test_an_edited_yaml_is_read_again_and_a_resolved_table_cannot_change_it(layered):
    """The parsed YAML is cached (boards resolve thousands of records), by the file's text: an
    edit (a tuning writing its pick) is seen at once, and what a caller changes is its own copy."""
    assert resolve("layered", "pointmass")["tol"] == 0.25
    hparams.presets("layered").clear()
    hparams._table("layered")[1]["pointmass"]["tol"] = 0.75
    assert resolve("layered", "pointmass")["tol"] == 0.25
    layered.write_text(LAYERS.replace("tol: 0.25", "tol: 0.125"))
    assert resolve("layered", "pointmass")["tol"] == 0.125


def test_a_bad_yaml_entry_names_its_layer(layered):
    layered.write_text(LAYERS + "salamander:\n  n_itr: 3\n")
    with pytest.raises(HParamError, match=r"unknown hyperparameter 'n_itr' \(layered.yaml salamander\)"):
        resolve("layered", "salamander")
    resolve("layered", "pointmass")  # other envs are unaffected
    layered.write_text("default:\n  n_iter: lots\n")
    with pytest.raises(HParamError, match="n_iter must be int"):
        resolve("layered", "pointmass")


def test_set_values_are_coerced_to_the_default_type():
    params = resolve("hmm", "pointmass", {"n_iter": 7, "tol": 1})
    assert params["n_iter"] == 7 and params["tol"] == 1.0 and isinstance(params["tol"], float)


@pytest.mark.parametrize("spec", [s for s in suite.methods() if s.hparams_file], ids=lambda s: s.id)
def test_shipped_yamls_hold_only_what_differs_from_the_code(spec):
    defaults = signature_defaults(method_class(spec.id))
    table = yaml.safe_load(open(spec.hparams_file)) or {}
    for layer, values in table.items():
        if layer in (SEARCH_SPACE, SEARCH_SPACE_BY_ENV):
            search_space(spec.id)  # validates both
            continue
        if layer == "presets":  # named configurations: they may restate a code default on purpose
            for name, preset in hparams.presets(spec.id).items():
                assert set(preset) <= set(defaults), (spec.id, name)
            continue
        if layer == "best":  # env -> a declared preset, which resolves on that env
            for env, name in values.items():
                assert env in suite.envs() and name in table["presets"], (spec.id, env, name)
                run_params(spec.id, env, preset=name)
            continue
        assert layer in ("default", "smoke") or layer in suite.envs(), f"{spec.id}: {layer!r} is no env id"
        # An env entry over a YAML default that moved a key must restate the code default to put it back;
        # ``smoke`` lies over env entries and presets too, so it is held to the code defaults only.
        below = {**defaults, **(table.get("default") or {})} if layer in suite.envs() else defaults
        for key, value in (values or {}).items():
            assert key in defaults and defaults[key] is not inspect.Parameter.empty, (spec.id, layer, key)
            assert value != below[key], f"{spec.id} {layer}: {key}={value!r} repeats what it would inherit"


@pytest.mark.parametrize("override, message", [
    ({"n_itr": 5}, "unknown hyperparameter 'n_itr'"),
    ({"n_iter": "many"}, "n_iter must be int"),
    ({"n_iter": 2.5}, "n_iter must be int"),
    ({"include_obs": 1}, "include_obs must be bool"),
    ({"seed": 3}, "set by the harness"),
])
def test_bad_overrides_are_clear_errors(override, message):
    with pytest.raises(HParamError, match=message):
        resolve("hmm", "pointmass", override)


def test_parse_overrides_uses_yaml_scalars():
    assert parse_overrides(["a=3", "b=0.5", "c=true", "d=full"]) == {"a": 3, "b": 0.5, "c": True, "d": "full"}
    with pytest.raises(HParamError):
        parse_overrides(["novalue"])


@pytest.mark.parametrize("overrides", [
    {"hmm.n_iter": 5, "n_iter": 9, "n_modes": 4},
    {"n_iter": 9, "hmm.n_iter": 5, "n_modes": 4},
], ids=["specific-first", "bare-first"])
def test_method_specific_override_beats_bare_whatever_the_order(overrides):
    per = split_overrides(overrides, ["hmm", "random"])
    assert per == {"hmm": {"n_iter": 5, "n_modes": 4}, "random": {"n_iter": 9, "n_modes": 4}}


def test_override_of_a_method_not_in_the_run_is_an_error():
    with pytest.raises(HParamError, match="'slds' is not in this run"):
        split_overrides({"slds.x": 1}, ["hmm"])


def test_added_params_at_their_earlier_value_are_not_recorded():
    """swmpo's error_dims and refine_assign came after committed records: at the value those runs
    had, a run does not record them (same run id as before); any other value is recorded."""
    params = run_params("swmpo", "lidar-racing")
    assert "error_dims" not in params and "refine_assign" not in params
    tuned = run_params("swmpo", "lidar-racing", {"error_dims": "dynamics", "refine_assign": "likelihood"})
    assert tuned["error_dims"] == [16, 17] and tuned["refine_assign"] == "likelihood"
    assert canonical("hmm", {"decode": "viterbi", "k": 1}) == {"k": 1}
    assert canonical("hmm", {"decode": "filter"}) == {"decode": "filter"}
    assert canonical("no-such-method", {"decode": "viterbi"}) == {"decode": "viterbi"}


def test_a_matrix_resumes_over_runs_recorded_before_a_param_was_added(tmp_path):
    from bench.harness import make_specs, recorded_ok
    from bench.records import RunRecord, append

    (spec,) = make_specs(["hmm"], ["toy-switching"], [0], "smoke")
    old = RunRecord(run_id="hmm-toy-switching-s0-old", method="hmm", env="toy-switching", seed=0, profile="smoke",
                    status="ok", error=None, metrics={}, params={**spec.params, "decode": "viterbi"},
                    protocol=spec.protocol, wall_time_s=1.0, started_at="", version="0", git_commit="x")
    append(old, tmp_path)
    assert spec.run_id in recorded_ok(tmp_path) and old.run_id in recorded_ok(tmp_path)


PRESETS = """
presets:
  more:
    n_restarts: 4    # beats the env entry, beaten by --set
    tol: 0.125
  diag:
    covariance_type: diag
best:
  pointmass: more
smoke:
  n_iter: 3          # the smoke profile's budget: beats the preset, beaten by --set
  n_restarts: 1
"""


def test_a_preset_sits_between_the_env_entry_and_set_and_smoke_budgets_above_it(layered):
    from bench.hparams import best_preset, preset_name

    layered.write_text(LAYERS + PRESETS)
    params = resolve("layered", "pointmass", preset="more")
    assert (params["n_iter"], params["tol"], params["n_restarts"]) == (11, 0.125, 4)
    assert resolve("layered", "pointmass", {"n_restarts": 9}, preset="more")["n_restarts"] == 9
    smoke = resolve("layered", "pointmass", preset="more", profile="smoke")
    assert (smoke["n_iter"], smoke["n_restarts"], smoke["tol"]) == (3, 1, 0.125)
    assert resolve("layered", "pointmass", {"n_iter": 5}, preset="more", profile="smoke")["n_iter"] == 5
    assert resolve("layered", "pointmass", profile="quick")["n_iter"] == 11  # only smoke has a layer
    # best: the env's own preset, or none; an unknown name is one clear error.
    assert (best_preset("layered", "pointmass"), best_preset("layered", "salamander")) == ("more", "")
    assert preset_name("layered", "pointmass", "best") == "more"
    assert preset_name("layered", "salamander", "best") == ""
    with pytest.raises(HParamError, match="unknown preset 'mor'; its presets: diag, more"):
        preset_name("layered", "pointmass", "mor")


def test_a_preset_extends_its_base_and_overrides_it(layered):
    """``base: OTHER`` starts a preset from another's expanded values, its own values win; an
    unknown base or a cycle is one clear error when the presets are read."""
    layered.write_text(LAYERS + PRESETS.replace("best:", """  more-diag:
    base: more
    covariance_type: diag
  most:
    base: more-diag
    tol: 0.0625
best:"""))
    assert hparams.presets("layered")["most"] == {"n_restarts": 4, "tol": 0.0625, "covariance_type": "diag"}
    params = resolve("layered", "pointmass", preset="most")
    assert (params["n_restarts"], params["tol"], params["covariance_type"]) == (4, 0.0625, "diag")
    layered.write_text(LAYERS + PRESETS.replace("best:", "  loose:\n    base: mroe\nbest:"))
    with pytest.raises(HParamError, match="preset 'loose' extends unknown preset 'mroe'"):
        hparams.presets("layered")
    layered.write_text(LAYERS + PRESETS.replace("    tol: 0.125", "    tol: 0.125\n    base: diag")
                       .replace("    covariance_type: diag", "    covariance_type: diag\n    base: more"))
    with pytest.raises(HParamError, match=r"preset 'more' extends itself \(more -> diag -> more\)"):
        hparams.presets("layered")


def test_presets_are_recorded_in_the_spec_hashed_only_when_set(layered):
    from bench.harness import make_specs

    layered.write_text(LAYERS + PRESETS)
    plain, = make_specs(["layered"], ["salamander"], [0], "quick", presets=["best"])  # salamander: no best
    assert plain.preset == "" and "preset" not in plain.to_json()
    named, = make_specs(["layered"], ["pointmass"], [0], "quick", presets=["best"])
    assert named.preset == "more" and named.params["n_restarts"] == 4
    same_params, = make_specs(["layered"], ["pointmass"], [0], "quick", {"n_restarts": 4, "tol": 0.125})
    assert same_params.params == named.params and same_params.run_id != named.run_id
    diag, = make_specs(["layered", "hmm"], ["pointmass"], [0], "quick", presets=["diag"])[:1]
    assert diag.preset == "diag"
    with pytest.raises(HParamError, match="no method of this run declares it"):
        make_specs(["hmm"], ["pointmass"], [0], "quick", presets=["diag"])
    with pytest.raises(HParamError, match="method 'sac' is not in this run"):
        make_specs(["layered"], ["pointmass"], [0], "quick", presets=["sac.more"])


def test_yaml_defaults_and_env_entries_keep_the_papers_algorithm():
    """The default row of a method with ``paper_values`` is the paper's algorithm: no YAML
    default or env entry sets one of those hyperparameters to another value (presets may), the
    code defaults are the paper's values, and the docstring marks each as beyond the paper."""
    from bench.hparams import SECTIONS

    checked = 0
    for spec in suite.methods():
        cls = method_class(spec.id)
        paper = getattr(cls, "paper_values", {})
        if not paper or spec.hparams_file is None:
            continue
        defaults = signature_defaults(cls)
        doc = inspect.getdoc(cls)
        for key, value in paper.items():
            assert defaults[key] == value, key
            assert f"{key}: [beyond the paper]" in doc, key
        table = yaml.safe_load(open(spec.hparams_file)) or {}
        for block, entries in table.items():
            if block in SECTIONS and block != "default":
                continue
            for key, value in (entries or {}).items():
                assert key not in paper or value == paper[key], f"{spec.id} {block}: {key}={value!r}"
        checked += 1
    assert checked >= 1


def test_a_run_without_an_added_param_is_labelled_with_its_earlier_value():
    # sac_trainer=sb3 is the value every earlier control record ran with, so it is not recorded
    # (canonical); the label still says the run is not the stacked default.
    from bench.harness import make_specs

    sb3 = make_specs(["sac"], ["pointmass"], [0], "quick", {"sac_trainer": "sb3"}, tasks=["control"])[0]
    stacked = make_specs(["sac"], ["pointmass"], [0], "quick", tasks=["control"])[0]
    assert "sac_trainer" not in sb3.params
    assert settings("sac", "pointmass", sb3.params, "control", "quick") == "sac_trainer=sb3"
    assert settings("sac", "pointmass", stacked.params, "control", "quick") == "default"
