"""Every suite environment is registered here, with the suite and with gymnasium.

Adding an environment = one module (its docstring is the env's card) + one ``register`` call.
"""

from __future__ import annotations

import gymnasium

from bench.registry import Registry
from bench.specs import EnvSpec, budgets

ENVS: Registry[EnvSpec] = Registry("env")


def register(spec: EnvSpec) -> EnvSpec:
    """Register with the suite and, under the same entry point, with gymnasium (not a parallel
    env: PettingZoo has no registry; ``bench.rollout.make_env`` builds it from its entry point)."""
    ENVS.register(spec)
    if not spec.multi_agent and spec.gym_id not in gymnasium.registry:
        default_steps = spec.profiles["quick"].episode_steps
        gymnasium.register(spec.gym_id, entry_point=spec.entry_point, max_episode_steps=default_steps)
    return spec


register(
    EnvSpec(
        id="toy-switching",
        gym_id="modebench/ToySwitching-v0",
        entry_point="envs.toy_switching:ToySwitchingEnv",
        mode_names=("left", "right"),
        offline_variants={"layout-0": {"layout_seed": 0}, "layout-1": {"layout_seed": 1}},
        active_variant=("active-100", {"layout_seed": 100}),
        behaviour_policy="envs.toy_switching:behaviour_policy",
        profiles=budgets(control=True, smoke={"offline_episodes": 4},
                         quick={"rl_steps": 5000, "eval_every": 500},
                         paper={"test_episodes": 20, "rl_steps": 20000, "eval_every": 1000}),
        description="two-mode region-switching linear system (smoke tests)",
    )
)

register(
    EnvSpec(
        id="pointmass",
        gym_id="modebench/PointMass-v0",
        paper=True,
        entry_point="envs.pointmass:PointMassEnv",
        mode_names=("land", "water", "ice"),
        offline_variants={f"layout-{i}": {"layout_seed": i} for i in range(3)},
        active_variant=("active-1000", {"layout_seed": 1000}),
        behaviour_policy="envs.pointmass:behaviour_policy",
        # quick control: 20,000 real steps, where the paper already shows SAC's gap (issue 28), 10 seeds
        profiles=budgets(control=True,
                         quick={"fit_time_limit_s": 900, "rl_steps": 20000, "eval_episodes": 10, "rl_seeds": 10},
                         paper={"offline_episodes": 200, "rl_steps": 75000}),
        description="2-D point mass on land, water (drag + current) and ice (low friction)",
        dynamics_dims=(2, 3),
    )
)

register(
    EnvSpec(
        id="lidar-racing",
        gym_id="modebench/LidarRacing-v0",
        paper=True,
        entry_point="envs.lidar_racing:LidarRacingEnv",
        mode_names=("asphalt", "gravel", "ice", "mud"),
        offline_variants={f"layout-{i}": {"layout_seed": i} for i in range(8)},
        active_variant=("active-100", {"layout_seed": 100, "surfaces": ("asphalt", "gravel", "ice")}),
        behaviour_policy="envs.lidar_racing:behaviour_policy",
        # smoke: rslds's fit takes ~190 s alone here and ran past 300 s beside the rest of the suite
        # on 2 cores; the limit guards against hangs, not against a loaded machine.
        profiles=budgets(control=True, smoke={"offline_episodes": 2, "fit_time_limit_s": 600},
                         quick={"offline_episodes": 10, "fit_time_limit_s": 900,
                                "rl_seeds": 10},  # issue 28: 10 control seeds
                         paper={"episode_steps": 400}),
        description="kinematic car with a 16-ray LiDAR on a walled track; surfaces asphalt, gravel, ice, mud",
        dynamics_dims=(16, 17),  # speed and yaw rate
    )
)

register(
    EnvSpec(
        id="salamander",
        gym_id="modebench/Salamander-v0",
        paper=True,
        entry_point="envs.salamander:SalamanderEnv",
        mode_names=("land", "water"),
        offline_variants={f"layout-{i}": {"layout_seed": i} for i in range(3)},
        active_variant=("active-100", {"layout_seed": 100}),
        behaviour_policy="envs.salamander:behaviour_policy",
        profiles=budgets(control=True, smoke={"offline_episodes": 2, "active_episodes": 1, "test_episodes": 2},
                         quick={"offline_episodes": 10, "episode_steps": 600, "eval_every": 2000, "eval_episodes": 3},
                         paper={"offline_episodes": 50, "test_episodes": 20, "episode_steps": 1000}),
        description="MuJoCo amphibious salamander robot walking on land and swimming in pools",
    )
)

register(
    EnvSpec(
        id="bipedal-hardcore",
        gym_id="modebench/BipedalHardcore-v0",
        paper=True,
        entry_point="envs.bipedal_hardcore:BipedalHardcoreEnv",
        mode_names=("grass", "stump", "stairs", "pit"),
        # start_mix = probabilities of starting on the pad / before a stump / stairs / pit.
        offline_variants={
            "stump-pit": {"layout_seed": 0, "start_mix": (0.1, 0.4, 0.2, 0.3)},
            "stairs": {"layout_seed": 1, "start_mix": (0.1, 0.3, 0.4, 0.2)},
            "stump-stairs": {"layout_seed": 2, "start_mix": (0.1, 0.4, 0.3, 0.2)},
        },
        active_variant=("active-pit-100", {"layout_seed": 100, "start_mix": (0.1, 0.25, 0.25, 0.4)}),
        behaviour_policy="envs.bipedal_hardcore:behaviour_policy",
        # smoke's limit as lidar-racing's: rslds under a loaded suite. quick: walkers fall, so episodes
        # are short (~125 steps): 60 per variant give ~22k transitions.
        profiles=budgets(control=True, smoke={"fit_time_limit_s": 600},
                         quick={"offline_episodes": 60, "episode_steps": 300, "fit_time_limit_s": 900},
                         paper={"episode_steps": 500, "rl_steps": 200000, "eval_every": 10000}),
        description="gymnasium BipedalWalkerHardcore; mode = terrain under the hull (grass, stump, stairs, pit), "
                    "seen in the observation, not distinct in the dynamics",
        dynamics_dims=tuple(range(14)),  # the walker's own state
        observational_modes=True,  # the card: identifiable from o (0.96), one rigid ground of one friction
        min_mode_share=0.03,  # obstacles are a few columns wide; the issue asks for >= 3% each
    )
)

# -- synthetic switching systems from the literature (REDSDS, Ansari et al. 2021): no actions, no
# control task (rl_steps 0). Quick: about REDSDS's scale per fit at a fraction of its data, so a
# swmpo quick fit stays well under a minute on one core.
register(
    EnvSpec(
        id="bouncing-ball",
        gym_id="modebench/BouncingBall-v0",
        entry_point="envs.bouncing_ball:BouncingBallEnv",
        mode_names=("down", "up"),
        offline_variants={"slow": {"speed_low": 0.0, "speed_high": 0.25},
                          "fast": {"speed_low": 0.25, "speed_high": 0.5}},
        active_variant=("active-redsds", {"speed_low": 0.0, "speed_high": 0.5}),
        behaviour_policy="envs.bouncing_ball:behaviour_policy",
        profiles=budgets(smoke={"active_episodes": 1, "test_episodes": 2},
                         quick={"offline_episodes": 60, "active_episodes": 5, "test_episodes": 30, "episode_steps": 100},
                         paper={"offline_episodes": 1000, "active_episodes": 10, "test_episodes": 500,
                                "episode_steps": 100}),
        description="REDSDS 1-D bouncing ball between 0 and 10; mode = direction of motion; no actions",
        # a slow ball's direction is lost in the noise (0.94 on the test's data, 0.87 with bench diagnose
        # --profile quick): methods have to filter over several steps
        known_limits={"single_step_identifiable": "slow balls: single transitions reach ~0.89 in expectation, not 0.9"},
    )
)

register(
    EnvSpec(
        id="three-mode",
        gym_id="modebench/ThreeMode-v0",
        entry_point="envs.three_mode:ThreeModeEnv",
        mode_names=("mode-0", "mode-1", "mode-2"),
        offline_variants={"cyclic": {"transitions": ((0.1, 0.8, 0.1), (0.1, 0.1, 0.8), (0.8, 0.1, 0.1))},
                          "reverse": {"transitions": ((0.1, 0.1, 0.8), (0.8, 0.1, 0.1), (0.1, 0.8, 0.1))}},
        active_variant=("active-redsds", {"transitions": ((0.1, 0.2, 0.7), (0.3, 0.5, 0.2), (0.3, 0.3, 0.4))}),
        behaviour_policy="envs.three_mode:behaviour_policy",
        profiles=budgets(smoke={"active_episodes": 1, "test_episodes": 2},
                         quick={"offline_episodes": 40, "active_episodes": 5, "test_episodes": 20},
                         paper={"offline_episodes": 1000, "active_episodes": 10, "test_episodes": 500}),
        description="REDSDS 3-mode SLDS: 2-D latent, 1-D emission, explicit durations <= 20; no actions",
        known_limits={"single_step_identifiable": "1-D emission of a 2-D latent: single transitions reach 0.73, not 0.9",
                      "distinct_dynamics": "the latent is unobserved: mode-0's own one-step error is 0.79x mode-1's"},
    )
)

# -- multi-agent (a PettingZoo ParallelEnv): no gymnasium id, no control task (rl_steps 0). Each
# agent's stream is one episode of the data, so a profile's episode counts are env episodes of 2
# agents each: quick holds pointmass's quick number of agent episodes.
register(
    EnvSpec(
        id="multi-pointmass",
        gym_id="",
        entry_point="envs.multi_pointmass:MultiPointMassEnv",
        mode_names=("land", "water", "ice"),
        offline_variants={f"layout-{i}": {"layout_seed": i} for i in range(3)},
        active_variant=("active-1000", {"layout_seed": 1000}),
        behaviour_policy="envs.multi_pointmass:behaviour_policy",
        # smoke: rslds's fit took 144 s on a loaded 2-core machine (11-D latents): as lidar-racing's.
        profiles=budgets(smoke={"offline_episodes": 1, "active_episodes": 1, "test_episodes": 1, "fit_time_limit_s": 600},
                         quick={"offline_episodes": 10, "active_episodes": 2, "test_episodes": 5, "fit_time_limit_s": 900},
                         paper={"active_episodes": 3, "test_episodes": 25}),
        description="2 point masses on pointmass's land/water/ice maps; elastic collisions, wakes in water",
        dynamics_dims=(2, 3),  # the agent's own velocity
        api="parallel",
        # measured, and 0.96 / 0.17-0.29x with collisions off: tests/test_env_multi_pointmass.py
        known_limits={"single_step_identifiable": "collision impulses: single transitions reach 0.87, not 0.9",
                      "distinct_dynamics": "collision impulses: own-mode errors 0.63-0.70x the best other's"},
    )
)

register(
    EnvSpec(
        id="cheetah-terrain",
        gym_id="modebench/CheetahTerrain-v0",
        entry_point="envs.cheetah_terrain:CheetahTerrainEnv",
        mode_names=("ground", "ice", "mud"),
        offline_variants={f"layout-{i}": {"layout_seed": i} for i in range(3)},
        active_variant=("active-100", {"layout_seed": 100}),
        behaviour_policy="envs.cheetah_terrain:behaviour_policy",
        # smoke: rslds's fit took 135 s beside other agents' jobs on 2 cores: as lidar-racing's.
        profiles=budgets(control=True,
                         smoke={"offline_episodes": 2, "active_episodes": 1, "test_episodes": 2, "fit_time_limit_s": 600},
                         quick={"offline_episodes": 10, "episode_steps": 300, "eval_every": 2000, "eval_episodes": 3,
                                "rl_seeds": 10},  # issue 28: 10 control seeds
                         paper={"offline_episodes": 50, "test_episodes": 20, "episode_steps": 500}),
        description="dm_control cheetah running over ground, ice (low friction) and mud (drag) patches",
        dynamics_dims=tuple(range(8, 18)),  # the velocities
    )
)
