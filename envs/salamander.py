"""salamander: an amphibious MuJoCo robot that walks on land and swims in pools.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``salamander`` | ``modebench/Salamander-v0`` | Box(-inf, inf, (35,)) | Box(-1, 1, (12,)) | ``land``, ``water`` |

Robot: five capsule segments (head first, along +x) joined by four yaw hinges, and four legs
(on segments 1 and 3), each with a hip swing (yaw) and a hip lift (roll) joint: 12 position
actuators. An action in [-1, 1] maps linearly onto each joint's range. Robot geoms collide with
the terrain but never with each other, so legs cannot catch on neighbouring segments.

Terrain: land (top at z = 0) for x < the first shore, then alternating pools and strips of
land along +x. A pool is a depression of depth ``POOL_DEPTH`` with a ramp at each end, so the
robot can walk in and out, filled with water up to z = 0.

Water: MuJoCo's ellipsoid fluid model is on (water density and viscosity) and each robot geom's
fluid coefficient ``model.geom_fluid[g, 0]`` is set to its submerged fraction twice per step,
floored at a tiny positive value (0 would make MuJoCo fall back to inertia-box drag, on land
too). Buoyancy (water density times the submerged volume), a heave damping that stops the body
bobbing, and a righting torque that keeps the trunk upright act through ``data.xfrc_applied``.
One step is ``FRAME_SKIP`` = 10 physics steps of 5 ms (0.05 s).

Observation (float32, no absolute position): 12 joint angles, 12 joint velocities, gravity in
the frame of the middle segment (3), its heading (cos yaw, sin yaw), the centre-of-mass linear
velocity in the world frame (3, indices ``VEL_SLICE``) and the middle segment's angular velocity
in its own frame (3).

Modes: ``water`` while at least half of the robot's mass is submerged, ``land`` otherwise (so
the switch happens on the ramps, where the depth passes about the body's height); the mode
returned with o_t is computed from the same state as the water forces applied at the start of
the step from o_t. The dynamics differ clearly: the scripted trot (``gait_action``) makes about
0.21 m/s on land and drifts backwards afloat (-0.05 to -0.09 m/s), the swimming undulation makes
0.25 to 0.29 m/s afloat and 0.02 to 0.06 m/s on average on land.

Task: forward progress: reward = the centre-of-mass x velocity after the step (m/s), readable
from the observation, so ``reward_fn`` is exact. Never terminates; the time limit truncates.

Variants: ``layout_seed`` draws where the shores and pools lie (first shore, pool and land
lengths); offline layouts 0, 1, 2, held-out active layout 100. ``reset`` starts the robot at a
random x along the course (land or water) with a small random heading and joint pose.
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from envs._common import never_terminates  # noqa: E402

MODE_NAMES = ("land", "water")
LAND, WATER = 0, 1

N_SEG = 5
SEG_LEN = 0.1
SEG_RADIUS = 0.025
LEG_RADIUS = 0.012
LEG_OUT, LEG_DOWN = 0.045, 0.045  # foot offset from the hip
KP_BODY, KP_LEG = 4.0, 3.0
JOINT_DAMPING = {"body": 0.15, "leg": 0.06}  # N m s/rad; the trunk is near-critically damped
CONTACT_SOLREF = "0.02 1"
LEG_SEGMENTS = (1, 3)
IMU_SEGMENT = 2  # orientation and angular velocity are read here, between the girdles
BODY_DENSITY = 900.0
WATER_DENSITY = 1000.0
WATER_VISCOSITY = 0.0009
POOL_DEPTH = 0.3
RAMP_LEN = 1.2
FLUID_FLOOR = 1e-6  # never 0: see the module docstring
RIGHTING_GAIN = 0.4  # N m per rad of tilt at full submersion
HEAVE_DAMPING = 12.0  # N s/m per kg at full submersion, about 0.4 of critical for a trunk segment
TIMESTEP = 0.005
FRAME_SKIP = 10
COURSE_START, COURSE_END = -6.0, 40.0
SPAWN_RANGE = (-1.0, 16.0)

# Joint order: body yaw 1..4, then per leg (FL, FR, RL, RR) swing, lift.
LEG_NAMES = ("FL", "FR", "RL", "RR")
BODY_RANGE = 0.6
SWING_RANGE = 0.8
LIFT_RANGE = 0.8
N_JOINTS = (N_SEG - 1) + 2 * len(LEG_NAMES)
OBS_DIM = 2 * N_JOINTS + 3 + 2 + 3 + 3
VEL_SLICE = slice(2 * N_JOINTS + 5, 2 * N_JOINTS + 8)


def _layout(layout_seed: int) -> list[tuple[float, float]]:
    """Pools as (x_start, x_end) of the water surface, drawn from the layout seed."""
    rng = np.random.default_rng(layout_seed)
    pools = []
    x = float(rng.uniform(0.5, 3.0))  # first shore
    while x < COURSE_END - 8.0:
        length = float(rng.uniform(3.0, 6.0))
        pools.append((x, x + length))
        x += length + float(rng.uniform(1.5, 4.0))
    return pools


def _box(name: str, centre: tuple[float, float, float], half: tuple[float, float, float],
         pitch: float = 0.0, extra: str = "") -> str:
    quat = (np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0)
    return (f'<geom name="{name}" type="box" pos="{centre[0]:.4f} {centre[1]:.4f} {centre[2]:.4f}" '
            f'size="{half[0]:.4f} {half[1]:.4f} {half[2]:.4f}" '
            f'quat="{quat[0]:.6f} {quat[1]:.6f} {quat[2]:.6f} {quat[3]:.6f}" {extra}/>')


def _terrain_xml(pools: list[tuple[float, float]]) -> str:
    """Land boxes, pool floors, ramps (top surfaces meet at the shore lines) and water volumes."""
    ground = 'class="terrain" material="ground"'
    thick, width = 0.1, 20.0
    parts, x = [], COURSE_START
    theta = float(np.arctan2(POOL_DEPTH, RAMP_LEN))
    half_ramp = 0.5 * float(np.hypot(RAMP_LEN, POOL_DEPTH))
    normal_down = thick * np.array([-np.sin(theta), -np.cos(theta)])
    for i, (a, b) in enumerate(pools):
        parts.append(_box(f"land{i}", ((x + a) / 2, 0, -thick), ((a - x) / 2, width, thick), 0.0, ground))
        mid = np.array([a + RAMP_LEN / 2, -POOL_DEPTH / 2]) + normal_down
        parts.append(_box(f"ramp_in{i}", (mid[0], 0, mid[1]), (half_ramp, width, thick), theta, ground))
        mid = np.array([b - RAMP_LEN / 2, -POOL_DEPTH / 2]) + normal_down * np.array([-1, 1])
        parts.append(_box(f"ramp_out{i}", (mid[0], 0, mid[1]), (half_ramp, width, thick), -theta, ground))
        fa, fb = a + RAMP_LEN, b - RAMP_LEN
        parts.append(_box(f"floor{i}", ((fa + fb) / 2, 0, -POOL_DEPTH - thick),
                          ((fb - fa) / 2 + 0.05, width, thick), 0.0, ground))
        parts.append(_box(f"water{i}", ((a + b) / 2, 0, -POOL_DEPTH / 2), ((b - a) / 2, 2.0, POOL_DEPTH / 2),
                          0.0, 'contype="0" conaffinity="0" rgba="0.2 0.45 0.85 0.35" group="1"'))
        x = b
    parts.append(_box("land_end", ((x + COURSE_END) / 2, 0, -thick), ((COURSE_END - x) / 2, width, thick), 0.0,
                      ground))
    return "\n".join(parts)


def _leg_xml(name: str, side: int) -> str:
    foot = (0.0, side * LEG_OUT, -LEG_DOWN)
    return f"""
        <body name="leg_{name}" pos="{-SEG_LEN / 2:.3f} {side * SEG_RADIUS:.3f} 0">
          <joint name="{name}_swing" axis="0 0 1" range="{-SWING_RANGE} {SWING_RANGE}"/>
          <joint name="{name}_lift" axis="{side} 0 0" range="{-LIFT_RANGE} {LIFT_RANGE}"/>
          <geom name="leg_{name}" type="capsule" size="{LEG_RADIUS}" fromto="0 0 0 {foot[0]} {foot[1]} {foot[2]}"/>
        </body>"""


def _robot_xml() -> str:
    def segment(i: int) -> str:
        joint = "" if i == 0 else (f'<joint name="yaw{i}" axis="0 0 1" range="{-BODY_RANGE} {BODY_RANGE}" '
                                    f'damping="{JOINT_DAMPING["body"]}"/>')
        legs = ""
        if i in LEG_SEGMENTS:
            front = i == LEG_SEGMENTS[0]
            legs = _leg_xml("FL" if front else "RL", 1) + _leg_xml("FR" if front else "RR", -1)
        child = segment(i + 1) if i + 1 < N_SEG else ""
        pos = "0 0 0" if i == 0 else f"{-SEG_LEN:.3f} 0 0"
        free = '<freejoint name="root"/>' if i == 0 else ""
        return f"""
      <body name="seg{i}" pos="{pos}">
        {free}{joint}
        <geom name="seg{i}" type="capsule" size="{SEG_RADIUS}" fromto="0 0 0 {-SEG_LEN * 0.9:.3f} 0 0"
              material="{'head' if i == 0 else 'skin'}"/>
        {legs}{child}
      </body>"""

    return segment(0)


def build_xml(pools: list[tuple[float, float]]) -> str:
    """The MJCF of the robot on a course with the given pools."""
    joints = [f"yaw{i}" for i in range(1, N_SEG)]
    for leg in LEG_NAMES:
        joints += [f"{leg}_swing", f"{leg}_lift"]
    actuators = "\n".join(f'<position joint="{j}" kp="{KP_BODY if j.startswith("yaw") else KP_LEG}" '
                          f'ctrlrange="-1 1" gear="1"/>' for j in joints)
    return f"""
<mujoco model="salamander">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" density="{WATER_DENSITY}"
          viscosity="{WATER_VISCOSITY}"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <joint damping="{JOINT_DAMPING['leg']}" armature="0.0005"/>
    <geom contype="2" conaffinity="1" density="{BODY_DENSITY}" fluidshape="ellipsoid" friction="1 0.01 0.001"
          condim="3" solref="{CONTACT_SOLREF}"/>
    <default class="terrain"><geom contype="1" conaffinity="2" fluidshape="none"/></default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.45 0.4 0.3" rgb2="0.5 0.45 0.35" width="256"
             height="256"/>
    <material name="ground" texture="grid" texrepeat="2 2" texuniform="true"/>
    <material name="skin" rgba="0.25 0.5 0.2 1"/>
    <material name="head" rgba="0.6 0.4 0.1 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    {_terrain_xml(pools)}
    {_robot_xml()}
  </worldbody>
  <actuator>
    {actuators}
  </actuator>
</mujoco>"""


class SalamanderEnv(gym.Env):
    """Amphibious salamander robot; ``info["mode"]`` (land 0, water 1) at reset and every step."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    mode_names = MODE_NAMES

    def __init__(self, layout_seed: int = 0, frame_skip: int = FRAME_SKIP, render_mode: str | None = None,
                 width: int = 320, height: int = 240):
        self.layout_seed = layout_seed
        self.frame_skip = frame_skip
        self.render_mode = render_mode
        self.width, self.height = width, height
        self.pools = _layout(layout_seed)
        self._pool_lo = np.array([a for a, _ in self.pools])
        self._pool_hi = np.array([b for _, b in self.pools])
        self.model = mujoco.MjModel.from_xml_string(build_xml(self.pools))
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * frame_skip
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (N_JOINTS,), np.float32)
        m = self.model
        self._geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] > 0])
        self._bodies = m.geom_bodyid[self._geoms]
        assert len(set(self._bodies)) == len(self._bodies), "one geom per robot body"
        size = m.geom_size[self._geoms]
        self._geom_r, self._geom_h = size[:, 0].copy(), size[:, 1].copy()
        volume = np.pi * self._geom_r**2 * 2 * self._geom_h + 4 / 3 * np.pi * self._geom_r**3
        self._lift_full = WATER_DENSITY * 9.81 * volume
        self._geom_mass = m.body_mass[self._bodies]
        self._heave_damping = HEAVE_DAMPING * self._geom_mass
        self._trunk = np.array([m.body(f"seg{i}").id for i in range(N_SEG)])
        self._trunk_in_geoms = np.array([np.flatnonzero(self._bodies == t)[0] for t in self._trunk])
        self._hinge_qpos = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        self._hinge_qvel = np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        self._ctrl_scale = m.jnt_range[m.actuator_trnid[:, 0], 1].copy()
        self._total_mass = float(m.body_subtreemass[self._trunk[0]])
        self._frac = np.zeros(len(self._geoms))
        self._renderer: mujoco.Renderer | None = None
        self._camera = mujoco.MjvCamera()
        self._camera.distance, self._camera.elevation, self._camera.azimuth = 1.6, -25.0, 120.0

    # --- water -------------------------------------------------------------------------------
    def submerged_fractions(self) -> np.ndarray:
        """Per robot geom, the fraction of its vertical extent under the water surface."""
        d, g = self.data, self._geoms
        pos = d.geom_xpos[g]
        extent = self._geom_r + self._geom_h * np.abs(d.geom_xmat[g, 8])  # capsule axis = local z
        frac = np.clip((extent - pos[:, 2]) / (2 * extent), 0.0, 1.0)
        x = pos[:, 0:1]
        frac *= ((x > self._pool_lo) & (x < self._pool_hi)).any(axis=1)
        return frac

    def _apply_water(self) -> None:
        """Fluid coefficients, buoyancy and righting torque from the current state."""
        m, d, b = self.model, self.data, self._bodies
        frac = self._frac = self.submerged_fractions()
        m.geom_fluid[self._geoms, 0] = np.maximum(frac, FLUID_FLOOR)
        # Heave damping stands in for the wave radiation that would stop the body bobbing.
        omega, r = d.cvel[b, :3], d.xipos[b] - d.subtree_com[self._trunk[0]]
        v_z = d.cvel[b, 5] + omega[:, 0] * r[:, 1] - omega[:, 1] * r[:, 0]
        d.xfrc_applied[b, 2] = (self._lift_full - self._heave_damping * v_z) * frac
        # Righting torque = gain * frac * (z_body x e_z) = gain * frac * (z_y, -z_x, 0).
        t = self._trunk
        gain = RIGHTING_GAIN * frac[self._trunk_in_geoms]
        d.xfrc_applied[t, 3] = gain * d.xmat[t, 5]
        d.xfrc_applied[t, 4] = -gain * d.xmat[t, 2]

    def current_mode(self) -> int:
        """``water`` when at least half the robot's mass is submerged (from the last update)."""
        wet_mass = float(self._frac @ self._geom_mass) / float(self._geom_mass.sum())
        return WATER if wet_mass >= 0.5 else LAND

    def terrain_height(self, x: float) -> float:
        """Height of the ground (land, ramp or pool floor) at x."""
        for a, b in self.pools:
            if a <= x <= b:
                return -POOL_DEPTH * min(1.0, (x - a) / RAMP_LEN, (b - x) / RAMP_LEN)
        return 0.0

    @property
    def com_x(self) -> float:
        """The robot's centre-of-mass x (privileged; not in the observation)."""
        return float(self.data.subtree_com[self._trunk[0], 0])

    # --- gym API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        options = options or {}
        x = float(options.get("x", self.np_random.uniform(*SPAWN_RANGE)))
        yaw = float(self.np_random.uniform(-0.3, 0.3))
        ground = self.terrain_height(x)
        d.qpos[0:3] = (x, 0.0, max(ground, -0.03) + 0.06)
        d.qpos[3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        d.qpos[self._hinge_qpos] = self.np_random.uniform(-0.1, 0.1, m.nu) * self._ctrl_scale
        d.ctrl[:] = d.qpos[self._hinge_qpos] / self._ctrl_scale
        mujoco.mj_forward(m, d)
        self._apply_water()
        return self._obs(), {"mode": self.current_mode()}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(N_JOINTS), -1.0, 1.0)
        self.data.ctrl[:] = a
        # Water forces are refreshed mid-step too so buoyancy tracks the body as it moves.
        half = self.frame_skip // 2
        mujoco.mj_step(self.model, self.data, nstep=half)
        self._apply_water()
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip - half)
        self._apply_water()
        obs = self._obs()
        reward = float(obs[VEL_SLICE][0])
        return obs, reward, False, False, {"mode": self.current_mode()}

    def _obs(self) -> np.ndarray:
        """Proprioception; see the module docstring for the layout."""
        m, d = self.model, self.data
        mujoco.mj_subtreeVel(m, d)
        imu = self._trunk[IMU_SEGMENT]
        rot = d.xmat[imu].reshape(3, 3)
        gravity = -rot[2]  # world -z in the segment's frame
        heading = rot[:2, 0] / max(np.hypot(rot[0, 0], rot[1, 0]), 1e-9)
        ang_vel = rot.T @ d.cvel[imu, :3]
        return np.concatenate([
            d.qpos[self._hinge_qpos], d.qvel[self._hinge_qvel], gravity, heading,
            d.subtree_linvel[self._trunk[0]], ang_vel,
        ]).astype(np.float32)

    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward (N, 35), (N, 12), (N, 35) -> (N,): centre-of-mass x velocity after the step."""
        return np.asarray(next_obs, dtype=np.float32)[:, VEL_SLICE][:, 0].astype(np.float64)

    termination_fn = staticmethod(never_terminates)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        self._camera.lookat[:] = self.data.subtree_com[self._trunk[0]]
        self._renderer.update_scene(self.data, self._camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# --- behaviour policy ------------------------------------------------------------------------
WALK, SWIM = 0, 1
GAIT_FREQ = {WALK: 2.0, SWIM: 2.5}  # Hz
LEG_PHASE = np.array([0.0, np.pi, np.pi, 0.0])  # trot: FL with RR, FR with RL
LEG_SIDE = np.array([1.0, -1.0, 1.0, -1.0])  # a positive swing moves a left foot back, a right one forward
HEADING_GAIN = {WALK: 0.3, SWIM: -0.3}  # a constant bend steers a walker and a swimmer oppositely


def gait_action(gait: int, t: float, turn: float = 0.0) -> np.ndarray:
    """Scripted CPG targets (normalised) at time t: a trot (``WALK``) or an undulation (``SWIM``).

    The parameters were tuned by a small grid search for speed on land (walk) and afloat (swim).
    ``turn`` in [-1, 1] biases the body bend (positive turns left).
    """
    phi = 2 * np.pi * GAIT_FREQ[gait] * t
    act = np.zeros(N_JOINTS)
    if gait == WALK:
        # Standing body wave a quarter cycle ahead of the girdles; feet lift while swinging forward.
        act[: N_SEG - 1] = 0.5 * np.sin(phi + np.pi / 2) * np.array([1.0, 0.5, -0.5, -1.0])
        leg_phi = phi + LEG_PHASE
        act[N_SEG - 1 :: 2] = 0.9 * np.cos(leg_phi) * LEG_SIDE
        act[N_SEG :: 2] = 0.8 * np.clip(np.sin(leg_phi - 0.4), 0.0, None) - 0.2
    else:
        # Travelling wave head to tail (half a wavelength on the body), legs reached forward.
        act[: N_SEG - 1] = np.sin(phi - np.pi * np.arange(1, N_SEG) / (N_SEG - 1))
        act[N_SEG - 1 :: 2] = -0.9 * LEG_SIDE
        act[N_SEG :: 2] = 0.0
    act[: N_SEG - 1] += HEADING_GAIN[gait] * turn
    return np.clip(act, -1.0, 1.0)


def heading_turn(env: gym.Env) -> float:
    """Turn command steering the body axis (tail to head, privileged state) back to +x."""
    base = env.unwrapped
    axis = base.data.xpos[base._trunk[0]] - base.data.xpos[base._trunk[-1]]
    return float(np.clip(-2.0 * np.arctan2(axis[1], axis[0]), -1.0, 1.0))


def behaviour_policy(env: gym.Env, seed: int, p_right_gait: float = 0.75, noise: float = 0.05,
                     noise_corr: float = 0.9):
    """CPG gaits chosen from the privileged mode, with noise, plus a heading controller.

    Every 1 to 3 s a gait is drawn: the one suited to the current mode with probability
    ``p_right_gait``, the other otherwise, so actions alone do not give the mode away.
    Temporally correlated Gaussian noise
    (AR(1), stationary std ``noise``, correlation ``noise_corr`` per step) is added to every
    target: i.i.d. noise of that size makes single transitions too erratic to model. Reset puts
    the robot on land or in water.
    """
    rng = np.random.default_rng(seed)
    base = env.unwrapped
    state = {"t": float(rng.uniform(0, 10)), "gait": WALK, "hold": 0, "noise": np.zeros(N_JOINTS)}
    innovation = noise * np.sqrt(1.0 - noise_corr**2)

    def policy(obs: np.ndarray) -> np.ndarray:
        if state["hold"] <= 0:
            right = SWIM if base.current_mode() == WATER else WALK
            state["gait"] = right if rng.random() < p_right_gait else 1 - right
            state["hold"] = int(rng.integers(20, 60))
        state["hold"] -= 1
        act = gait_action(state["gait"], state["t"], heading_turn(base))
        state["t"] += base.dt
        state["noise"] = noise_corr * state["noise"] + innovation * rng.standard_normal(N_JOINTS)
        return np.clip(act + state["noise"], -1.0, 1.0).astype(np.float32)

    return policy
