"""``reset(seed=s)`` on a used instance reproduces a fresh instance's episode, for every env."""

from __future__ import annotations

import numpy as np
import pytest

from bench import suite
from bench.rollout import make_env


def _episode(env, seed: int, steps: int = 300) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(steps):
        action = (0.3 * rng.uniform(-1, 1, env.action_space.shape)).astype(np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        out.append(obs)
        if terminated or truncated:
            break
    return np.asarray(out)


# A parallel env's reset determinism is tested in its own file (tests/test_env_multi_pointmass.py).
@pytest.mark.parametrize("env_id", [s.id for s in suite.envs() if not s.multi_agent])
def test_reset_with_a_seed_reproduces_a_fresh_instance(env_id):
    # bipedal-hardcore diverged at step 43-80 on seeds 2, 4, 5 and 7 of these before each reset
    # got a fresh Box2D world.
    variant = suite.envs().spec(env_id).active_variant[0]
    used = make_env(env_id, variant, 300)
    for seed in range(8):
        _episode(used, 1000 + seed)
        fresh = make_env(env_id, variant, 300)
        np.testing.assert_array_equal(_episode(used, seed), _episode(fresh, seed), err_msg=f"seed {seed}")
        fresh.close()
    used.close()
