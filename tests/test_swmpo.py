"""SWMPO's stages on systems where the answer is known (toy-switching and hand-made sequences)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch
from sklearn.tree import DecisionTreeClassifier

from bench.episode import Episode, ModeDataset
from bench.metrics import apply_mapping, match_labels
from bench.rollout import rollout
from methods.swmpo import SWMPO, format_fsm, pipeline, to_dot
from methods.swmpo.budget import train_steps
from methods.swmpo.decoding import StickyChain, chain_nll
from methods.swmpo.features import Scaler, Standardiser, Transitions
from methods.swmpo.fsm import FSM
from methods.swmpo.method import FITTED
from methods.swmpo.mode_inference import encoder_inputs, soft_modes, train_mode_inference
from methods.swmpo.partition import kmeans_modes, transition_labels
from methods.swmpo.primitives import Primitives, StackedMLP
from methods.swmpo.pruning import default_eps, prune_labels, segments
from methods.swmpo.restarts import by_chain_likelihood
from methods.swmpo.synthesis import fit_predicates
from methods.swmpo.trees import constant_tree, tree_to_dict

torch.set_num_threads(1)

TINY = {"eq1_epochs": 30.0, "primitive_epochs": 30.0, "refine_epochs": 10.0,
        "min_steps": 150, "max_steps": 600, "n_restarts": 1}


def matched_accuracy(true: np.ndarray, pred: np.ndarray) -> float:
    return float(np.mean(apply_mapping(pred, match_labels(true, pred)) == true))


@pytest.fixture(scope="module")
def toy_offline():
    layout0 = rollout("toy-switching", "layout-0", 6, 200, 0)
    return [*layout0, *rollout("toy-switching", "layout-1", 6, 200, 1000)]


@pytest.fixture(scope="module")
def toy_dataset(toy_offline):
    active = rollout("toy-switching", "active-100", 3, 200, 5000)
    return ModeDataset(offline=[e.without_labels() for e in toy_offline],
                       active=[e.without_labels() for e in active], n_modes=2, env_id="toy-switching")


@pytest.fixture(scope="module")
def toy_test():
    return rollout("toy-switching", "active-100", 4, 200, 9000)


@pytest.fixture(scope="module")
def fitted(toy_dataset):
    return SWMPO(seed=0, **TINY).fit(toy_dataset)


def test_eq1_lowers_error_and_kmeans_on_z_recovers_toy_modes(toy_offline):
    tr = Transitions.of(toy_offline)
    std = Standardiser.fit(tr.obs, tr.act, tr.nxt)
    x, y = std.inputs(tr.obs, tr.act), std.target(tr.obs, tr.nxt)
    enc = encoder_inputs(std.obs.transform(tr.obs), std.act.transform(tr.act), y)
    pairs = tr.consecutive_pairs()
    res = train_mode_inference(enc, x, y, pairs, steps=1000, seed=0)
    assert res.final_mse < 0.1 * res.initial_mse
    assert res.final_mse < 0.5 * res.prior_mse  # z carries the regime
    labels, _ = kmeans_modes(soft_modes(res.model, enc)[pairs], 2, seed=0)
    true = np.concatenate([e.transition_modes for e in toy_offline])
    assert matched_accuracy(true[pairs + 1], labels) >= 0.9  # z from transition t-1 labels t


def test_transition_labels_give_each_first_transition_its_successors_label():
    """Eq. 1's point of transition t is z of t - 1, so an episode's first transition has none and
    takes its successor's label; a residual point per transition labels every one as it is."""
    starts = np.array([0, 3, 4, 7])  # episodes of 3, 1 and 3 transitions
    pairs = Transitions.of([_episode_of_length(n) for n in (3, 1, 3)]).consecutive_pairs()
    assert pairs.tolist() == [0, 1, 4, 5]
    got = transition_labels(np.array([1, 2, 3, 4]), pairs + 1, starts)
    assert got.tolist() == [1, 1, 2, 0, 3, 3, 4]  # the one-transition episode has no point and no successor
    assert transition_labels(np.arange(7)[::-1], np.arange(7), starts).tolist() == [6, 5, 4, 3, 2, 1, 0]


def test_the_stage_registries_are_the_hyperparameters_choices():
    constraints = SWMPO.param_constraints
    for key, registry in (("partition_input", pipeline.PARTITION_INPUTS), ("refine_assign", pipeline.REFINE_ASSIGN),
                          ("restart_select", pipeline.RESTART_SELECT), ("synthesis_data", pipeline.SYNTHESIS_DATA)):
        assert set(registry) == constraints[key], key
        assert next(iter(registry)) == SWMPO.paper_values[key], key  # the paper's entry first


def test_pruning_removes_a_one_step_switch_and_keeps_a_long_segment():
    rng = np.random.default_rng(0)
    true = np.array([0] * 30 + [1] * 30)
    errors = np.where(np.eye(2, dtype=bool)[true], 0.01, 1.0) * rng.uniform(0.5, 1.5, (60, 2))
    labels = true.copy()
    labels[10] = 1  # spurious: primitive 1 only marginally better there
    errors[10] = [0.012, 0.010]
    pruned = prune_labels(labels, errors, eps=0.5)
    assert pruned[10] == 0
    np.testing.assert_array_equal(pruned, true)
    # A short segment that the neighbours explain badly is genuine and stays.
    labels2 = true.copy()
    labels2[10:12] = 1
    errors2 = errors.copy()
    errors2[10:12] = [1.0, 0.01]
    np.testing.assert_array_equal(prune_labels(labels2, errors2, eps=0.5)[10:12], [1, 1])
    # With eps = 0 the marginal switch is not explained "within tolerance" and stays too.
    assert prune_labels(labels, errors, eps=0.0)[10] == 1
    assert segments(np.array([0, 0, 1, 0])) == [(0, 2, 0), (2, 3, 1), (3, 4, 0)]


def test_default_eps_is_the_midpoint_of_the_lower_error_ratio():
    rng = np.random.default_rng(1)
    best = rng.uniform(0.5, 1.5, 1000)
    errors = np.stack([best, 9.0 * best], axis=1)  # the runner-up is always 9x worse
    assert default_eps(errors) == pytest.approx(2.0)


def _toy_fsm(trees: dict[int, dict], features: str = "transition") -> FSM:
    torch.manual_seed(0)
    std = Standardiser(Scaler(np.zeros(1), np.ones(1)), Scaler(np.zeros(1), np.ones(1)),
                       Scaler(np.zeros(1), np.ones(1)))
    return FSM(StackedMLP(2, 2, 1, 8, 1), std, sorted(trees), trees, features)


def test_predicate_tree_reproduces_a_known_threshold_rule():
    # A hysteresis switch on a 1-D AR(1) walk: 0 -> 1 when x' > 0.5, 1 -> 0 when x' < -0.5.
    def simulate(seed: int, n: int = 3000):
        rng = np.random.default_rng(seed)
        x = np.zeros(n + 1)
        for t in range(n):
            x[t + 1] = 0.9 * x[t] + rng.normal(0, 0.4)
        labels = np.zeros(n, dtype=np.int64)
        for t in range(1, n):
            prev = labels[t - 1]
            labels[t] = 1 if (prev == 0 and x[t] > 0.5) else 0 if (prev == 1 and x[t] < -0.5) else prev
        act = rng.uniform(-1, 1, (n, 1))
        return x[:-1, None], act, x[1:, None], labels

    obs, act, nxt, labels = simulate(0)
    feats = np.hstack([obs, act, nxt]).astype(np.float32)
    trees = fit_predicates([feats], [labels], max_depth=3, seed=0)
    fsm = _toy_fsm(trees)
    rules = {(t["source"], t["target"]): t["rules"] for t in fsm.to_json()["transitions"]}
    assert set(rules) == {(0, 1), (1, 0)}
    (up,), (down,) = rules[(0, 1)], rules[(1, 0)]
    assert [c["feature"] for c in up] == ["next_obs[0]"] and up[0]["op"] == ">"
    assert [c["feature"] for c in down] == ["next_obs[0]"] and down[0]["op"] == "<="
    assert abs(up[0]["threshold"] - 0.5) < 0.05 and abs(down[0]["threshold"] + 0.5) < 0.05
    # On a fresh walk the FSM follows the rule once the first switch has fixed its state.
    obs, act, nxt, labels = simulate(1)
    tracked = fsm.track(obs, act, nxt)
    first = int(np.argmax(np.abs(nxt[:, 0]) > 0.55)) + 1
    assert np.mean(tracked[first:] == labels[first:]) >= 0.99


def test_compiled_trees_agree_with_sklearn():
    rng = np.random.default_rng(2)
    feats = rng.normal(size=(500, 3)).astype(np.float32)
    target = (feats[:, 0] + 0.5 * feats[:, 2] > 0).astype(np.int64)
    tree = DecisionTreeClassifier(max_depth=5, random_state=0).fit(feats, target)
    fsm = _toy_fsm({0: tree_to_dict(tree, tree.classes_), 1: constant_tree(1)})
    got = fsm.next_state(torch.zeros(500, dtype=torch.long), torch.as_tensor(feats)).numpy()
    np.testing.assert_array_equal(got, tree.predict(feats))
    assert (fsm.next_state(torch.ones(500, dtype=torch.long), torch.as_tensor(feats)) == 1).all()


def test_stacked_primitives_grouped_equals_each_own_network():
    torch.manual_seed(0)
    net = StackedMLP(3, 4, 2, 16, 2)
    x = torch.randn(50, 4)
    mode = torch.randint(0, 3, (50,))
    every = net.forward_all(x)
    torch.testing.assert_close(net.forward_grouped(x, mode), every[mode, torch.arange(50)])


def test_fit_identifies_toy_modes_and_run_info(fitted, toy_test):
    true = np.concatenate([e.transition_modes for e in toy_test])
    pred = np.concatenate([fitted.predict_modes(e.without_labels()) for e in toy_test])
    assert pred.shape == true.shape
    assert matched_accuracy(true, pred) >= 0.9
    info = json.loads(json.dumps(fitted.run_info()))
    assert info["fsm_size"]["n_states"] == 2 and info["fsm_size"]["n_transitions"] >= 2
    assert info["fsm_size"]["n_tree_nodes"] >= 4
    assert len(info["primitive_errors"]) == 2 and info["eps"] >= 0
    assert set(info["fit_times_s"]) == {"mode_inference", "partition", "primitives", "pruning", "synthesis"}
    text = format_fsm(info["fsm"])
    assert "0 -> 1 when" in text and "1 -> 0 when" in text
    dot = to_dot(info["fsm"])
    assert dot.startswith("digraph fsm {") and "s0 -> s1" in dot and "s1 -> s0" in dot
    assert "0 -> 1" in SWMPO.describe_run(info)


FITTED_ATTRIBUTES = (*FITTED, "primitives_", "standardiser_", "fsm_")


def _as_comparable(value):
    """A fitted attribute as plain data, so that equality means the same fitted state."""
    if isinstance(value, torch.nn.Module):
        return {k: v.tolist() for k, v in value.state_dict().items()}
    if isinstance(value, FSM):
        return value.to_json()
    if isinstance(value, Standardiser):
        return value.to_dict()
    if isinstance(value, np.ndarray):
        return (value.dtype.kind, value.shape, np.nan_to_num(value, nan=-1.0).tolist())
    if isinstance(value, dict):
        return {k: _as_comparable(v) for k, v in value.items()}
    return value


def test_save_load_round_trip(fitted, toy_test, tmp_path):
    path = tmp_path / "swmpo.pt"
    fitted.save(path)
    loaded = SWMPO.load(path)
    assert loaded.get_params() == fitted.get_params()
    assert {name for name in vars(fitted) if name.endswith("_")} == set(FITTED_ATTRIBUTES)  # every one saved
    for name in FITTED_ATTRIBUTES:
        assert _as_comparable(getattr(loaded, name)) == _as_comparable(getattr(fitted, name)), name
    assert type(loaded.n_modes_) is int and type(loaded.eps_) is float and type(loaded.switch_rate_) is float
    assert loaded.fsm_.primitives is loaded.primitives_ and loaded.fsm_.standardiser is loaded.standardiser_
    assert loaded.run_info()["fsm"] == fitted.run_info()["fsm"]
    for decode in ("viterbi", "segment", "track"):
        before, after = (copy.copy(m).set_params(decode=decode) for m in (fitted, loaded))
        for ep in toy_test:
            np.testing.assert_array_equal(after.predict_modes(ep), before.predict_modes(ep), err_msg=decode)


def test_same_seed_same_predictions(fitted, toy_dataset, toy_test):
    again = SWMPO(seed=0, **TINY).fit(toy_dataset)
    for ep in toy_test:
        np.testing.assert_array_equal(again.predict_modes(ep), fitted.predict_modes(ep))


@pytest.mark.parametrize("features", ["transition", "transition+errors"])
def test_batched_step_equals_per_sample_loop(fitted, features):
    base = fitted.fsm_
    trees = base.trees
    if features != base.features:  # trees over this feature set's columns
        rng = np.random.default_rng(3)
        n_feats = len(FSM(base.primitives, base.standardiser, base.states, base.trees, features).names)
        trees = {}
        for s in base.states:
            x = rng.normal(size=(300, n_feats)).astype(np.float32)
            tree = DecisionTreeClassifier(max_depth=3, random_state=0).fit(x, (x[:, -1] > 0).astype(int))
            trees[s] = tree_to_dict(tree, tree.classes_)
    fsm = FSM(base.primitives, base.standardiser, base.states, trees, features)
    g = torch.Generator().manual_seed(0)
    state = torch.randint(0, 2, (64,), generator=g)
    obs = torch.randn(64, 2, generator=g)
    act = torch.rand(64, 1, generator=g) * 2 - 1
    next_obs, next_state = fsm.step(state, obs, act)
    for i in range(64):
        o1, s1 = fsm.step(state[i : i + 1], obs[i : i + 1], act[i : i + 1])
        torch.testing.assert_close(o1[0], next_obs[i], rtol=1e-5, atol=1e-5)
        assert int(s1[0]) == int(next_state[i])


def test_step_predicts_with_the_current_states_primitive(fitted, toy_test):
    """An imagined step is the prediction of the row's own state's primitive: that primitive's
    error on the imagined transition is zero and every other's is not; and on real transitions
    the state of the true mode predicts the next observation far better than the other state."""
    fsm = fitted.fsm_
    g = torch.Generator().manual_seed(0)
    state = torch.as_tensor(fsm.states)[torch.randint(len(fsm.states), (64,), generator=g)]
    obs, act = torch.randn(64, 2, generator=g), torch.rand(64, 1, generator=g) * 2 - 1
    next_obs, _ = fsm.step(state, obs, act)
    errors = fsm.errors(obs, act, next_obs)[:, fsm.states]
    own = errors[torch.arange(64), state]
    assert float(own.max()) < 1e-8 and bool((errors.min(dim=1).values == own).all())
    assert float(errors.max(dim=1).values.min()) > 1e-4
    true = np.concatenate([e.transition_modes for e in toy_test])
    pred = np.concatenate([fitted.predict_modes(e.without_labels()) for e in toy_test])
    state_of = {t: s for s, t in match_labels(true, pred).items() if t != -1}  # true mode -> FSM state
    o, a, n = (torch.as_tensor(np.concatenate(v), dtype=torch.float32)
               for v in zip(*(e.transitions() for e in toy_test)))
    right = torch.as_tensor([state_of[int(m)] for m in true])
    wrong = torch.as_tensor([state_of[1 - int(m)] for m in true])
    mse = {k: float(((fsm.step(s, o, a)[0] - n) ** 2).mean()) for k, s in (("right", right), ("wrong", wrong))}
    assert mse["right"] < 0.1 * mse["wrong"], mse
    assert mse["right"] < 0.1 * float(((n - o) ** 2).mean()), mse  # better than "nothing moves"


def test_decoders_viterbi_segment_and_track(fitted, toy_test):
    true = np.concatenate([e.transition_modes for e in toy_test])

    def decoded(decode: str) -> np.ndarray:
        model = copy.copy(fitted).set_params(decode=decode)
        return np.concatenate([model.predict_modes(e) for e in toy_test])

    for decode in ("viterbi", "segment", "track"):
        assert set(np.unique(decoded(decode))) <= set(fitted.fsm_.states)
        assert matched_accuracy(true, decoded(decode)) >= (0.9 if decode == "track" else 0.95), decode
    # "track" runs the FSM: it starts in the state whose primitive explains the first transition
    # best and then moves only as the current state's predicate tree says, one real step at a time.
    fsm, tracker = fitted.fsm_, copy.copy(fitted).set_params(decode="track")
    for ep in toy_test:
        labels = tracker.predict_modes(ep)
        o, a, n = (torch.as_tensor(v, dtype=torch.float32) for v in ep.transitions())
        first = fsm.errors(o[:1], a[:1], n[:1])[0]
        assert labels[0] == min(fsm.states, key=lambda s: float(first[s]))
        feats = fsm.predicate_features(o, a, n)
        for t in range(len(labels) - 1):
            rule = fsm.next_state(torch.as_tensor([labels[t]]), feats[t : t + 1])
            assert labels[t + 1] == int(rule[0]), t
    # ... causally: label t reads transitions before t only, so changing o_{cut+1} onwards (which
    # transitions cut and later contain) keeps labels 0..cut (viterbi's may change).
    ep = toy_test[0]
    cut = len(ep) // 2
    altered = copy.deepcopy(ep)
    altered.observations[cut + 1 :] = altered.observations[cut + 1 :][::-1]
    np.testing.assert_array_equal(tracker.predict_modes(altered)[: cut + 1], tracker.predict_modes(ep)[: cut + 1])
    with pytest.raises(ValueError, match="decode"):
        SWMPO(decode="bogus").fit(ModeDataset([], [], 2, "toy-switching"))


def test_viterbi_overrides_an_isolated_ambiguous_step():
    from methods.swmpo.decoding import decode_viterbi, viterbi

    errors = np.tile([0.001, 0.02], (40, 1))
    errors[20:] = [0.02, 0.001]  # a true switch at 20
    errors[8] = [0.0012, 0.001]  # one step where primitive 1 is marginally better
    path = decode_viterbi(errors, [0, 1], np.array([0.001, 0.001]), 0.01, n_dims=2, temperature=1.0)
    np.testing.assert_array_equal(path, [0] * 20 + [1] * 20)
    # Strong evidence still switches for a single step.
    assert viterbi(np.log([[1.0, 1e-4], [1e-9, 1.0], [1.0, 1e-4]]), 0.01).tolist() == [0, 1, 0]


def test_obs_dims_limit_what_the_networks_read(toy_dataset):
    model = SWMPO(seed=0, obs_dims=[1], **TINY).fit(toy_dataset)
    fsm = model.fsm_
    assert fsm.primitives.n_in == 1 + fsm.act_dim and fsm.obs_dim == 2
    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(32, 2, generator=g), torch.rand(32, 1, generator=g)
    state = torch.as_tensor(fsm.states)[torch.randint(len(fsm.states), (32,), generator=g)]
    moved = obs.clone()
    moved[:, 0] += 5.0  # dim 0 is not read: the predicted change stays the same
    torch.testing.assert_close(fsm.step(state, moved, act)[0] - moved, fsm.step(state, obs, act)[0] - obs)
    with pytest.raises(ValueError, match="obs_dims"):
        SWMPO(obs_dims=[2], **TINY).fit(toy_dataset)


def test_imagined_step_reads_errors_as_made_by_the_current_primitive(fitted):
    base = fitted.fsm_
    probe = FSM(base.primitives, base.standardiser, base.states, base.trees, "transition+errors")
    col = probe.names.index("logratio[1]")
    # 0 -> 1 when primitive 1 explains the last step (within e^1 of the best); 1 stays while it does.
    tree = {"feature": [col, -1, -1], "threshold": [1.0, 0.0, 0.0], "left": [1, -1, -1],
            "right": [2, -1, -1]}
    fsm = FSM(base.primitives, base.standardiser, [0, 1],
              {0: {**tree, "next_state": [-1, 1, 0]}, 1: {**tree, "next_state": [-1, 1, 0]}},
              "transition+errors")
    g = torch.Generator().manual_seed(1)
    obs, act = torch.randn(64, 2, generator=g), torch.rand(64, 1, generator=g)
    for s in (0, 1):
        state = torch.full((64,), s, dtype=torch.long)
        assert (fsm.step(state, obs, act)[1] == s).all()  # imagined: its own primitive made it
    # On real transitions the same tree reads the real errors and switches where 1 explains.
    nxt = fsm.step(torch.ones(64, dtype=torch.long), obs, act)[0]
    assert (fsm.next_state(torch.zeros(64, dtype=torch.long),
                           fsm.predicate_features(obs, act, nxt)) == 1).all()


def test_auto_n_modes_picks_the_toy_count(toy_dataset):
    model = SWMPO(seed=0, n_modes="auto", auto_candidates=(2, 3, 4), **TINY).fit(toy_dataset)
    scores = model.run_info()["auto_silhouette"]
    assert model.n_modes_ == 2 and sorted(scores) == [2, 3, 4]
    assert scores[2] > max(scores[3], scores[4])
    assert len(model.fsm_.states) <= 2


def test_restarts_keep_the_one_whose_primitives_explain_best(toy_dataset, fitted):
    model = SWMPO(seed=0, **{**TINY, "n_restarts": 2}).fit(toy_dataset)
    errors = model.run_info()["restart_errors"]
    assert len(errors) == 2 and errors[0] == pytest.approx(fitted.run_info()["restart_errors"][0])
    offline = Transitions.of(toy_dataset.offline)
    std = model.fsm_.standardiser
    kept = model.fsm_.errors(*(torch.as_tensor(v, dtype=torch.float32) for v in
                               (offline.obs, offline.act, offline.nxt))).min(dim=1).values.mean()
    assert float(kept) == pytest.approx(min(errors), rel=1e-4)
    # The restarts start from different seeds, so they are different solutions (one seed for all
    # would make the choice empty), and all share the one standardiser of the offline data.
    assert errors[0] != pytest.approx(errors[1], rel=1e-6)
    assert std.to_dict() == fitted.fsm_.standardiser.to_dict()


def test_chain_nll_prefers_a_persistent_partition_to_a_finer_phase_split():
    """A split by gait phase (labels alternating every 3 steps) can have the lower mean best
    error and still the higher negative log-likelihood under the sticky chain, which pays for
    every switch and reads each state's own error level."""
    rng = np.random.default_rng(2)
    mode = np.repeat([0, 1], 60)
    phase = (np.arange(120) // 3) % 2
    medium = np.where(mode[:, None] == np.arange(2), 0.09, 0.5) * rng.uniform(0.9, 1.1, (120, 2))
    gait = np.where(phase[:, None] == np.arange(2), 0.08, 0.3) * rng.uniform(0.9, 1.1, (120, 2))
    off = Transitions.of([_episode_of_length(120)])
    chain = StickyChain(None, 0.5, 10)  # SWMPO's defaults, 10 error dims

    def restart(errors, labels):
        return Primitives(labels, None, errors, {})

    by_medium, by_phase = restart(medium, mode), restart(gait, phase)
    assert by_phase.mean_best_error < by_medium.mean_best_error
    assert by_chain_likelihood(by_medium, off, chain) < by_chain_likelihood(by_phase, off, chain)
    # By hand: one episode, 2 states, 119 pairs with 1 switch at the estimated rate 1 / 119.
    v = np.array([np.median(medium[mode == m, m]) for m in range(2)])
    emission = -0.5 * 10 * 0.5 * (medium[np.arange(120), mode] / v[mode] + np.log(v[mode]))
    p = 1 / 119
    expected = -(emission.sum() + np.log(p) + 118 * np.log1p(-p)) / 120
    assert by_chain_likelihood(by_medium, off, chain) == pytest.approx(expected)
    one_state = -0.5 * 10 * 0.5 * (medium[:, 0] / v[0] + np.log(v[0]))  # no switch cost with one state
    assert chain_nll([medium], [np.zeros(120, np.int64)], 1, v, p, 10, 0.5) == pytest.approx(-one_state.mean())


def test_restart_select_keeps_the_restart_of_lowest_score(toy_dataset, monkeypatch):
    scored: list = []

    def score(primitives, off, chain):  # the second restart scores lower
        scored.append(primitives)
        return [2.0, 1.0][len(scored) - 1]

    monkeypatch.setitem(pipeline.RESTART_SELECT, "likelihood", score)
    model = SWMPO(seed=0, restart_select="likelihood", **{**TINY, "n_restarts": 2}).fit(toy_dataset)
    info = model.run_info()
    assert info["restart_kept"] == 1 and info["restart_scores"] == [2.0, 1.0] and len(scored) == 2
    offline = Transitions.of(toy_dataset.offline)
    kept = model.fsm_.errors(*(torch.as_tensor(v, dtype=torch.float32) for v in
                               (offline.obs, offline.act, offline.nxt))).min(dim=1).values.mean()
    assert float(kept) == pytest.approx(info["restart_errors"][1], rel=1e-4)
    default = SWMPO(seed=0, **{**TINY, "n_restarts": 2}).fit(toy_dataset).run_info()
    assert default["restart_scores"] == default["restart_errors"]
    assert default["restart_kept"] == int(np.argmin(default["restart_errors"]))


def test_refine_assign_rules():
    """error: the smallest error; likelihood: each primitive's own noise level counts, so a noisy
    primitive keeps a transition that a precise one explains only somewhat better in absolute
    error; viterbi: those likelihoods decoded with persistence, so a one-step blip is smoothed."""
    rng = np.random.default_rng(0)
    labels = np.repeat([0, 1], 50)
    errors = np.where(labels[:, None] == np.arange(2), 0.0, 5.0)  # each primitive explains its own half
    errors[:50, 0] = rng.uniform(0.005, 0.015, 50)  # primitive 0: precise
    errors[50:, 1] = rng.uniform(0.5, 1.5, 50)  # primitive 1: noisy
    errors[75] = [0.5, 0.8]  # a noisy-mode transition closer to the precise primitive
    off, chain = Transitions.of([_episode_of_length(100)]), StickyChain(None, 0.5, 1)
    assign = {rule: pipeline.REFINE_ASSIGN[rule](errors, labels, 2, off, chain) for rule in
              ("error", "likelihood", "viterbi")}
    assert assign["error"][75] == 0 and assign["likelihood"][75] == 1
    blip = errors.copy()
    blip[25] = [0.4, 0.45]  # within primitive 0's stretch; alone the likelihood prefers 1
    assert pipeline.REFINE_ASSIGN["likelihood"](blip, labels, 2, off, chain)[25] == 1
    assert pipeline.REFINE_ASSIGN["viterbi"](blip, labels, 2, off, chain)[25] == 0
    assert np.array_equal(assign["viterbi"], labels)


def test_a_given_switch_rate_makes_the_viterbi_refinement_keep_long_segments():
    """Labels that alternate every 3 steps estimate a high switch rate, so the viterbi round
    follows the errors' alternation; a given low rate (a prior on mode length) overrides the
    estimate and keeps the stretch each primitive explains better on average."""
    rng = np.random.default_rng(1)
    mode = np.repeat([0, 1], 60)
    phase = (np.arange(120) // 3) % 2  # the current labels: a split by phase, not by mode
    errors = np.where(phase[:, None] == np.arange(2), 0.8, 1.2) + rng.uniform(0, 0.05, (120, 2))
    errors[mode == 0, 0] -= 0.3  # primitive 0 explains the first mode a little better
    errors[mode == 1, 1] -= 0.3
    off = Transitions.of([_episode_of_length(120)])
    viterbi = pipeline.REFINE_ASSIGN["viterbi"]
    estimated = viterbi(errors, phase, 2, off, StickyChain(None, 0.5, 20))
    fixed = viterbi(errors, phase, 2, off, StickyChain(1e-3, 0.5, 20))
    assert np.sum(estimated[1:] != estimated[:-1]) > 10
    assert np.sum(fixed[1:] != fixed[:-1]) == 1 and np.mean(fixed == mode) > 0.95
    assert StickyChain(0.02, 0.5, 20).rate([phase]) == 0.02
    assert StickyChain(None, 0.5, 20).rate([phase]) == pytest.approx(39 / 119)


def test_synthesis_on_all_data_keeps_a_mode_the_active_budget_never_visits(toy_dataset, toy_offline, toy_test):
    """An active budget inside one mode gives the paper's synthesis one FSM state, so the other
    mode cannot be labelled; ``synthesis_data="all"`` synthesises from the offline episodes too."""
    ep = toy_offline[0]
    cuts = [0, *(np.flatnonzero(np.diff(ep.transition_modes)) + 1), len(ep)]
    start, stop = max(zip(cuts[:-1], cuts[1:]), key=lambda seg: seg[1] - seg[0])  # the longest visit
    assert stop - start >= 20
    one_mode = Episode.from_arrays(ep.observations[start:stop + 1], ep.actions[start:stop], ep.rewards[start:stop],
                                   ep.terminations[start:stop], ep.truncations[start:stop], None)
    data = ModeDataset(offline=toy_dataset.offline, active=[one_mode], n_modes=2, env_id="toy-switching")
    paper = SWMPO(seed=0, **TINY).fit(data)
    everything = SWMPO(seed=0, synthesis_data="all", **TINY).fit(data)
    assert len(paper.fsm_.states) == 1 and len(everything.fsm_.states) == 2
    acc = {name: np.mean([matched_accuracy(e.transition_modes, m.predict_modes(e.without_labels())) for e in toy_test])
           for name, m in (("paper", paper), ("all", everything))}
    assert acc["all"] > 0.95 > acc["paper"]
    stages = everything.stage_labels()
    assert len(stages["offline"]["synthesis"]) == sum(len(e) for e in toy_dataset.offline)
    assert len(stages["active"]["synthesis"]) == len(one_mode)


def test_window_mean_averages_within_each_episode_only():
    """Each row becomes the mean of the last W rows of its own episode (fewer at the start); a
    periodic component of period W averages out, a persistent offset stays."""
    from methods.swmpo.mode_inference import window_mean

    rows = np.arange(10, dtype=np.float32)[:, None]
    assert window_mean(rows, np.array([0, 4, 10]), 3).ravel().tolist() == [0, 0.5, 1, 2, 4, 4.5, 5, 6, 7, 8]
    assert window_mean(rows, np.array([0, 10]), 1) is rows
    t = np.arange(200)
    mode = (t >= 100).astype(np.float32)
    feats = np.stack([np.sin(2 * np.pi * t / 10) + mode], axis=1).astype(np.float32)
    smooth = window_mean(feats, np.array([0, 200]), 10).ravel()
    assert np.allclose(smooth[10:100], 0, atol=1e-5) and np.allclose(smooth[110:], 1, atol=1e-5)


def _episode_of_length(n: int):
    return Episode.from_arrays(np.zeros((n + 1, 1)), np.zeros((n, 1)), np.zeros(n), np.zeros(n, bool),
                               np.zeros(n, bool), None)


def test_centred_window_mean_reads_both_sides_within_the_episode():
    from methods.swmpo.mode_inference import window_mean

    rows = np.arange(10, dtype=np.float64)[:, None]
    got = window_mean(rows, np.array([0, 6, 10]), 3, centred=True).ravel()
    assert got.tolist() == [0.5, 1, 2, 3, 4, 4.5, 6.5, 7, 8, 8.5]


def test_residual_features_find_a_bias_that_an_input_split_hides():
    """Two input regions alternate every 5 steps (a gait) and change the outcome a lot; the mode,
    in 150-step segments, only adds a bias of one noise sd to the same input's outcome. k-means on
    the raw transitions splits the regions; on the windowed residuals of one model it finds the mode."""
    from methods.swmpo.residual import residual_features

    rng = np.random.default_rng(0)
    n_eps, length = 8, 600
    t = np.arange(n_eps * length)
    region = (t // 5) % 2
    mode = ((t % length) // 150 + t // length) % 2
    x = np.stack([region + 0.1 * rng.standard_normal(len(t)), rng.standard_normal(len(t))], axis=1)
    y = (3.0 * region + x[:, 1] + mode + rng.standard_normal(len(t)))[:, None]
    starts = np.arange(0, len(t) + 1, length)
    raw, _ = kmeans_modes(np.hstack([x, y]), 2, 0)
    assert matched_accuracy(mode, raw) < 0.6
    feats = residual_features(x, y, None, starts, 41, 32, 1, 1500, 256, 1e-2, 0)
    assert matched_accuracy(mode, kmeans_modes(feats, 2, 0)[0]) > 0.85
    unwindowed = residual_features(x, y, None, starts, 1, 32, 1, 1500, 256, 1e-2, 0)
    assert matched_accuracy(mode, kmeans_modes(unwindowed, 2, 0)[0]) < 0.7


def test_residual_partition_input_clusters_each_transitions_own_residual_features(toy_dataset):
    """Stage 2 reads the residual features of every transition, not z of the one before; Eq. 1 is skipped."""
    from methods.swmpo.residual import residual_features

    model = SWMPO(seed=0, partition_input="residual", residual_window=21, refine_rounds=0, **TINY).fit(toy_dataset)
    assert model.info_["eq1"] is None and model.info_["train_steps"]["eq1"] == 0
    off = Transitions.of(toy_dataset.offline)
    std = model.standardiser_
    x, y = std.inputs(off.obs, off.act), std.target(off.obs, off.nxt)
    feats = residual_features(x, y, std.error_dims, off.starts, 21, model.primitive_width, model.primitive_depth,
                              train_steps(model, model.primitive_epochs, len(off)), model.batch_size, model.lr, 0)
    np.testing.assert_array_equal(model.stage_labels_["offline"]["kmeans"], kmeans_modes(feats, 2, 0)[0])


def test_repartition_features_read_which_primitive_explains_the_neighbourhood():
    """Per step the wrong primitive is often the better one (heavy-tailed errors) and the overall
    error level drifts; over a window the mode's own primitive is better, whatever the level."""
    from methods.swmpo.residual import repartition_features

    rng = np.random.default_rng(1)
    mode = (np.arange(2000) // 100) % 2
    level = np.exp(np.sin(np.arange(2000) / 37.0))  # how hard the neighbourhood is, for both primitives
    errors = level[:, None] * rng.exponential(1.0, (2000, 2))
    errors[np.arange(2000), mode] *= 0.5
    starts = np.array([0, 1000, 2000])
    assert matched_accuracy(mode, np.argmin(errors, axis=1)) < 0.7
    feats = repartition_features(errors, starts, 41)
    np.testing.assert_allclose(feats.sum(axis=1), 0, atol=1e-9)
    assert matched_accuracy(mode, kmeans_modes(feats, 2, 0)[0]) > 0.9


def test_history_embeds_the_latest_differences_within_the_episode():
    from methods.swmpo.history import embed, embedded_error_dims, embedded_input_dims

    obs = np.array([[1.0, 10.0], [2.0, 30.0], [4.0, 60.0], [7.0, 100.0]])
    out = embed(obs, 3)
    np.testing.assert_array_equal(out[:, :2], obs)
    np.testing.assert_array_equal(out[:, 2:4], [[0, 0], [1, 20], [2, 30], [3, 40]])  # d_t
    np.testing.assert_array_equal(out[:, 4:], [[0, 0], [0, 0], [1, 20], [2, 30]])  # d_{t-1}
    assert embed(obs, 1).shape == obs.shape
    # obs_dims read each dim with its differences; error_dims default to the raw dims.
    assert embedded_input_dims([1], 2, 3) == [1, 3, 5] and embedded_input_dims(None, 2, 3) is None
    assert embedded_error_dims(None, 2, 3) == [0, 1] and embedded_error_dims(None, 2, 1) is None
    assert embedded_error_dims([1], 2, 3) == [1]
    with pytest.raises(ValueError, match="obs_dims must be observation dims in \\[0, 2\\)"):
        embedded_input_dims([2], 2, 3)


_AR2 = ((1.2, -0.8), (2 / 15, 0.8))  # equal variance and lag-1 correlation: one step cannot tell them apart


def _ar2_episode(rng, n=400, segment=50):
    modes = np.repeat(rng.permutation(np.arange(n // segment) % 2), segment)
    y = np.zeros(n + 1)
    y[:2] = rng.normal(0, 2.2, 2)
    for t in range(1, n):
        a1, a2 = _AR2[modes[t]]
        y[t + 1] = a1 * y[t] + a2 * y[t - 1] + rng.normal()
    return Episode.from_arrays(y[:, None], np.zeros((n, 0)), np.zeros(n), np.zeros(n, bool), np.zeros(n, bool),
                               np.append(modes, modes[-1]))


def test_history_identifies_modes_that_one_observation_cannot():
    """Two AR(2) modes with the same one-step statistics: (y_t, y_{t+1}) has one distribution in
    both, so the paper's primitives are at chance; with y_t - y_{t-1} they are exact models."""
    rng = np.random.default_rng(0)
    offline, test = [_ar2_episode(rng) for _ in range(12)], [_ar2_episode(rng) for _ in range(4)]
    dataset = ModeDataset([e.without_labels() for e in offline], [], 2)
    true = np.concatenate([e.transition_modes for e in test])
    accuracy = {}
    for history in (1, 2):
        model = SWMPO(seed=0, history=history, primitive_depth=0, **TINY).fit(dataset)
        pred = np.concatenate([model.predict_modes(e.without_labels()) for e in test])
        assert len(pred) == len(true)
        accuracy[history] = matched_accuracy(true, pred)
    assert accuracy[1] < 0.65 and accuracy[2] > 0.85, accuracy
    assert model.fsm_.standardiser.error_dims == (0,)  # errors on y's change only, not the lag's


def test_history_is_a_modes_task_choice():
    from bench.hparams import HParamError, resolve

    assert resolve("swmpo", "pointmass", {"history": 2})["history"] == 2
    assert "history" not in resolve("swmpo", "pointmass", {"history": 2}, task="control")
    with pytest.raises(HParamError, match="history must be"):
        resolve("swmpo", "pointmass", {"history": 0})
    with pytest.raises(ValueError, match="modes task"):
        SWMPO(history=2)._init_world_model(None, None)
