"""cheetah-terrain: dm_control's cheetah running along a track of ground, ice and mud patches.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``cheetah-terrain`` | ``modebench/CheetahTerrain-v0`` | Box(-inf, inf, (18,)) | Box(-1, 1, (6,)) | ``ground``, ``ice``, ``mud`` |

Robot: ``dm_control.suite.cheetah`` unchanged (its MJCF, 6 torque motors, joint springs and
damping, total mass 14 kg; the model is edited with ``dm_control.mjcf``), its task a subclass of
the suite's ``Cheetah`` run by ``dm_control.rl.control.Environment``. One step is
``N_SUB_STEPS`` = 10 physics steps of 0.01 s (0.1 s): at 0.05 s 14% of the behaviour policy's
steps had no contact at all (ground and ice do not differ in flight), at 0.1 s 3%.

Track: the suite's ground plane is replaced by boxes (top at z = 0) along +x, one per patch.
``layout_seed`` draws the patch sequence and lengths: the track starts on ground; a hazard (ice
or mud, drawn in shuffled rounds so each comes once per round) follows ground; after a hazard
comes ground with a per-layout probability (0.5 to 0.8), else the other hazard. Ground patches
are 12 to 30 m long, hazards 8 to 20 m.

Modes: the patch under the torso's centre (the ``rootx`` position) at o_t, and the surface
that patch sets for the whole step from o_t:

| mode | sliding friction | other |
|------|------------------|-------|
| ground | 0.4 (the suite's) | |
| ice | 0.005 | |
| mud | 0.8 | viscosity 5 Pa s (below) |

Mud is a viscous medium: over mud the model's ``opt.viscosity`` is 5 Pa s (0 elsewhere, density
0 throughout), so MuJoCo's inertia-box fluid model puts a linear drag on every body, in total
67 N s/m on the centre of mass (4.8 /s for the 14 kg cheetah), and a rotational drag. The surface
under the torso applies to every contact of the cheetah (its geoms take priority over the
patches' and carry that surface's friction) and sets the viscosity, so a step's dynamics are
exactly its label's (a simplification: for the metre in which the body straddles a boundary, the
feet on the other patch act as on the torso's). A development version with per-contact friction
(the surface under each foot) labelled the steps within 0.5 m of a boundary with 0.39 accuracy
(forest on [o, a, o' - o]) and the held-out layout with 0.91 overall, against 0.96 here.

What distinguishes the modes: on ice a contact cannot push horizontally, so the centre-of-mass
speed barely changes; mud brakes every body, in the air too; in flight ground and ice do not
differ. From the same state the open-loop gait averages 1.1 m/s over 2 s on ground, 0.03 on ice
and 0.3 in mud; coasting at 2 m/s without torque the cheetah keeps 1.8 m/s for 1 s on ice and
stops within 0.5 s on ground and in mud. The behaviour policy averages 0.95 m/s on ground, 0.46
on ice (mostly coasting in from ground) and 0.25 in mud. ``bench diagnose --profile quick``:
identifiability 0.96; per-mode forward models' own errors 0.15 / 0.07 / 0.08 (ground, ice,
mud) against at least 0.32 / 0.25 / 0.24 for another mode's model.

Observation (float32, no absolute position): as dm_control's cheetah, ``position`` = qpos
without ``rootx`` (0 ``rootz``, 1 ``rooty``, 2..7 the joint angles bthigh, bshin, bfoot,
fthigh, fshin, ffoot) and ``velocity`` = qvel (8 rootx, 9 rootz, 10 rooty, 11..16 the joints),
then 17 ``speed``, the suite's ``Physics.speed()`` (the torso subtree's centre-of-mass x
velocity). ``env.dynamics_dims`` = 8..17, the velocities.

Task: run forward: reward = ``speed`` after the step (m/s), unbounded, where the suite's run task
rewards ``min(speed / 10, 1)``; read from the observation, so ``reward_fn`` is exact. Never
terminates; the time limit truncates.

Variants: offline layouts 0, 1, 2 and the held-out active layout 100, all with the three
surfaces (``surfaces`` can drop hazards). ``reset`` draws the start x uniformly in 0..120 m and
the suite's random joint angles, then lets the cheetah settle for 200 physics steps (as the
suite does); ``options={"x": ...}`` sets the start.

Wrapper: a ``gymnasium.Env`` of its own rather than shimmy's ``DmControlCompatibilityV0``:
shimmy returns the dm_control observation as a ``Dict`` space and ``info`` without the mode,
and ``env.unwrapped`` (where the suite and gymnasium's checker read ``mode_names``,
``reward_fn`` and the RNG) would be shimmy's class; its ``np_random`` is a legacy
``RandomState``. Rendering: ``mujoco.Renderer`` from the suite's ``side`` camera (EGL headless);
ground keeps the suite's dark blue grid, ice is pale blue, mud brown.
"""

from __future__ import annotations

import collections
import os
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from dm_control import mjcf  # noqa: E402
from dm_control.mujoco import wrapper  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_control.suite import cheetah  # noqa: E402

from envs._common import never_terminates  # noqa: E402

MODE_NAMES = ("ground", "ice", "mud")
GROUND, ICE, MUD = 0, 1, 2
FRICTION = (0.4, 0.005, 0.8)  # sliding friction per surface
MUD_VISCOSITY = 5.0  # Pa s; MuJoCo's inertia-box drag then brakes the cheetah's centre of mass at ~4.8 /s
RGBA = ((0.45, 0.42, 0.35, 1.0), (0.75, 0.9, 1.0, 1.0), (0.35, 0.22, 0.1, 1.0))
TOTAL_MASS = 14.0  # the suite's ``settotalmass``
N_SUB_STEPS = 10  # physics steps of 0.01 s per control step
COURSE_START, COURSE_END = -50.0, 400.0
SPAWN_RANGE = (0.0, 120.0)
PATCH_LEN = {GROUND: (12.0, 30.0), ICE: (8.0, 20.0), MUD: (8.0, 20.0)}
P_GROUND_AFTER_HAZARD = (0.5, 0.8)
N_JOINTS = 6
OBS_DIM = 18
VEL_SLICE = slice(8, 18)
SPEED = 17  # observation index of the centre-of-mass x velocity


def layout(layout_seed: int, surfaces: tuple[int, ...] = (GROUND, ICE, MUD)) -> list[tuple[float, float, int]]:
    """Patches as (x_start, x_end, surface) drawn from the layout seed (see the module doc)."""
    if GROUND not in surfaces:
        raise ValueError("the track needs ground")
    rng = np.random.default_rng(layout_seed)
    hazards = [s for s in surfaces if s != GROUND]
    queue: list[int] = []

    def next_hazard(exclude: int) -> int:
        """Hazards come in shuffled rounds, each once per round, never twice in a row."""
        for _ in range(2):
            for i, h in enumerate(queue):
                if h != exclude:
                    return queue.pop(i)
            queue.extend(int(h) for h in rng.permutation(hazards))
        raise AssertionError("unreachable")

    p_ground = float(rng.uniform(*P_GROUND_AFTER_HAZARD))
    end = float(rng.uniform(2.0, 6.0))
    patches, x, prev = [(COURSE_START, end, GROUND)], end, GROUND
    while hazards and x < SPAWN_RANGE[1] + 100.0:
        if prev != GROUND and (len(hazards) == 1 or rng.random() < p_ground):
            prev = GROUND
        else:
            prev = next_hazard(prev)
        length = float(rng.uniform(*PATCH_LEN[prev]))
        patches.append((x, x + length, prev))
        x += length
    patches[-1] = (patches[-1][0], COURSE_END, patches[-1][2])
    return patches


def build_model(patches: list[tuple[float, float, int]]) -> mjcf.RootElement:
    """The suite's cheetah MJCF with its ground plane replaced by the patches."""
    xml, assets = cheetah.get_model_and_assets()
    root = mjcf.from_xml_string(xml, assets=assets)
    root.compiler.settotalmass = None  # deprecated in MuJoCo; CheetahTerrainEnv sets the mass
    root.find("geom", "ground").remove()
    root.find("default", "cheetah").geom.priority = 1  # the cheetah's friction rules its contacts
    root.asset.add("material", name="ice", rgba=RGBA[ICE], reflectance=0.2)
    root.asset.add("material", name="mud", rgba=RGBA[MUD])
    for i, (a, b, s) in enumerate(patches):
        root.worldbody.add("geom", name=f"patch{i}", type="box", pos=[(a + b) / 2, 0.0, -0.1],
                           size=[(b - a) / 2, 0.8, 0.1], friction=[FRICTION[s], 0.1, 0.1],
                           material="grid" if s == GROUND else MODE_NAMES[s])
    return root


class TerrainTask(cheetah.Cheetah):
    """The suite's cheetah task on patches: start x, the surface under the torso, speed as reward."""

    def __init__(self, patches: list[tuple[float, float, int]], random=None):
        super().__init__(random=random)
        self.patches = patches
        self._starts = np.array([a for a, _, _ in patches])
        self._surfaces = np.array([s for _, _, s in patches])
        self.start_x = 0.0

    def surface_at(self, x: float) -> int:
        i = int(np.searchsorted(self._starts, x, side="right")) - 1
        return int(self._surfaces[min(max(i, 0), len(self._surfaces) - 1)])

    def set_surface(self, physics: cheetah.Physics) -> int:
        """Friction of every cheetah contact and the viscosity from the surface under the torso."""
        surface = self.surface_at(float(physics.data.qpos[0]))
        physics.model.geom_friction[physics.model.geom_bodyid > 0, 0] = FRICTION[surface]
        physics.model.opt.viscosity = MUD_VISCOSITY if surface == MUD else 0.0
        return surface

    def initialize_episode(self, physics):
        physics.data.qpos[0] = self.start_x
        self.set_surface(physics)
        super().initialize_episode(physics)  # random joint angles, then 200 steps to settle

    def before_step(self, action, physics):
        super().before_step(action, physics)
        self.set_surface(physics)

    def get_observation(self, physics):
        obs = collections.OrderedDict()
        obs["position"] = physics.data.qpos[1:].copy()
        obs["velocity"] = physics.velocity()
        obs["speed"] = np.array([physics.speed()])
        return obs

    def get_reward(self, physics):
        return float(physics.speed())


class CheetahTerrainEnv(gym.Env):
    """dm_control's cheetah on surface patches; ``info["mode"]`` (ground 0, ice 1, mud 2)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    mode_names = MODE_NAMES
    dynamics_dims = tuple(range(VEL_SLICE.start, VEL_SLICE.stop))

    def __init__(self, layout_seed: int = 0, surfaces: tuple[str, ...] = MODE_NAMES,
                 render_mode: str | None = None, width: int = 320, height: int = 240):
        self.layout_seed = layout_seed
        self.surfaces = tuple(surfaces)
        self.render_mode = render_mode
        self.width, self.height = width, height
        self.patches = layout(layout_seed, tuple(MODE_NAMES.index(s) for s in self.surfaces))
        root = build_model(self.patches)
        model = wrapper.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        mujoco.mj_setTotalmass(model.ptr, TOTAL_MASS)
        self.physics = cheetah.Physics.from_model(model)
        mujoco.mj_setConst(model.ptr, self.physics.data.ptr)
        self.task = TerrainTask(self.patches, random=0)
        self._env = control.Environment(self.physics, self.task, time_limit=float("inf"),
                                        n_sub_steps=N_SUB_STEPS)
        self.dt = self._env.control_timestep()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (N_JOINTS,), np.float32)
        self._renderer: mujoco.Renderer | None = None

    @property
    def torso_x(self) -> float:
        """The torso's x (privileged; not in the observation)."""
        return float(self.physics.data.qpos[0])

    def current_mode(self) -> int:
        return self.task.surface_at(self.torso_x)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        self.task.start_x = float(options.get("x", self.np_random.uniform(*SPAWN_RANGE)))
        self.task._random = np.random.RandomState(int(self.np_random.integers(2**31)))
        timestep = self._env.reset()
        return self._flat(timestep.observation), {"mode": self.current_mode()}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(N_JOINTS), -1.0, 1.0)
        timestep = self._env.step(a)
        return self._flat(timestep.observation), float(timestep.reward), False, False, {"mode": self.current_mode()}

    @staticmethod
    def _flat(obs: collections.OrderedDict) -> np.ndarray:
        return np.concatenate([obs["position"], obs["velocity"], obs["speed"]]).astype(np.float32)

    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward (N, 18), (N, 6), (N, 18) -> (N,): the speed entry after the step."""
        return np.asarray(next_obs, dtype=np.float32)[:, SPEED].astype(np.float64)

    termination_fn = staticmethod(never_terminates)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.physics.model.ptr, self.height, self.width)
        self._renderer.update_scene(self.physics.data.ptr, camera="side")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# --- behaviour policy ------------------------------------------------------------------------
# An open-loop gait found by random search over sinusoids (amplitude, phase, bias per joint; one
# frequency) for speed on ground: about 2 m/s at 0.05 s steps, about 1 m/s with the noise below.
GAIT_AMPLITUDE = np.array([0.5, 0.8, 0.75, 0.35, 0.65, 0.95])
GAIT_FREQ = 3.7  # Hz
GAIT_PHASE = np.array([5.35, 1.75, 6.05, 1.25, 2.5, 0.7])
GAIT_BIAS = np.array([0.05, 0.15, 0.1, -0.3, 0.3, -0.1])


def gait_action(t: float, amplitude: float = 1.0, freq: float = 1.0) -> np.ndarray:
    """The open-loop gait's normalised torques at time t (s); ``amplitude`` and ``freq`` scale it."""
    phase = 2 * np.pi * GAIT_FREQ * freq * t + GAIT_PHASE
    return np.clip(amplitude * GAIT_AMPLITUDE * np.sin(phase) + GAIT_BIAS, -1.0, 1.0)


def behaviour_policy(env: gym.Env, seed: int, noise: float = 0.15,
                     noise_corr: float = 0.8) -> Callable[[np.ndarray], np.ndarray]:
    """The open-loop gait with its amplitude (0.7 to 1.15) and frequency (0.8 to 1.2 times)
    redrawn every 2 to 6 s, plus temporally correlated Gaussian noise (AR(1), stationary std
    ``noise``, correlation ``noise_corr`` per step). It never reads the mode."""
    rng = np.random.default_rng(seed)
    dt = env.unwrapped.dt
    state = {"t": float(rng.uniform(0, 1)), "hold": 0, "amp": 1.0, "freq": 1.0, "noise": np.zeros(N_JOINTS)}
    innovation = noise * np.sqrt(1.0 - noise_corr**2)

    def policy(obs: np.ndarray) -> np.ndarray:
        if state["hold"] <= 0:
            state["amp"], state["freq"] = float(rng.uniform(0.7, 1.15)), float(rng.uniform(0.8, 1.2))
            state["hold"] = int(rng.integers(20, 60))
        state["hold"] -= 1
        act = gait_action(state["t"], state["amp"], state["freq"])
        state["t"] += dt
        state["noise"] = noise_corr * state["noise"] + innovation * rng.standard_normal(N_JOINTS)
        return np.clip(act + state["noise"], -1.0, 1.0).astype(np.float32)

    return policy
