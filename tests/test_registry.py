from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import pytest

from bench import suite
from bench.registry import DuplicateIdError, Registry, UnknownIdError, load_entry_point
from bench.specs import CAPABILITIES
from envs import ENVS
from methods import METHODS


@dataclass(frozen=True)
class _Spec:
    id: str
    entry_point: str = "collections:OrderedDict"


def test_duplicate_id_raises():
    reg: Registry[_Spec] = Registry("thing")
    reg.register(_Spec("a"))
    with pytest.raises(DuplicateIdError):
        reg.register(_Spec("a"))


def test_unknown_id_suggests_closest():
    with pytest.raises(UnknownIdError, match="did you mean 'pointmass'"):
        ENVS.spec("pointmas")
    with pytest.raises(UnknownIdError, match="did you mean 'hmm'"):
        METHODS.spec("hmn")


def test_make_builds_from_entry_point():
    reg: Registry[_Spec] = Registry("thing")
    reg.register(_Spec("d"))
    assert reg.make("d", x=1) == {"x": 1}


@pytest.mark.parametrize("spec", ENVS.list(), ids=lambda s: s.id)
def test_env_spec_is_consistent_and_gymnasium_makes_it(spec):
    assert set(spec.profiles) == {"smoke", "quick", "paper"}
    assert spec.offline_variants and spec.active_variant[0] not in spec.offline_variants
    if spec.multi_agent:  # a PettingZoo ParallelEnv: no gymnasium id; built from its entry point
        assert spec.gym_id == "" and spec.gym_id not in gym.registry
        env = load_entry_point(spec.entry_point)(**spec.variant_kwargs(spec.active_variant[0]))
    else:
        assert spec.gym_id.startswith("modebench/")
        env = gym.make(spec.gym_id, **spec.variant_kwargs(spec.active_variant[0]))
    assert tuple(env.unwrapped.mode_names) == spec.mode_names
    env.close()


def test_required_envs_and_methods_registered():
    assert {"pointmass", "toy-switching"} <= set(ENVS.ids())
    assert {"oracle", "random", "hmm"} <= set(METHODS.ids())


def test_the_harness_reads_the_registries_the_packages_fill():
    """``bench.suite`` is the only way bench reaches the registries: it must hand out the
    packages' own registries (not copies), and every entry point in them must resolve."""
    assert suite.envs() is ENVS and suite.methods() is METHODS
    for spec in ENVS:
        assert isinstance(load_entry_point(spec.entry_point), type), spec.id
        assert callable(load_entry_point(spec.behaviour_policy)), spec.id
        assert spec.multi_agent or gym.spec(spec.gym_id).entry_point == spec.entry_point, spec.id
    for spec in METHODS:
        assert isinstance(load_entry_point(spec.entry_point), type), spec.id
        assert set(spec.capabilities) <= set(CAPABILITIES) and spec.capabilities, spec.id
