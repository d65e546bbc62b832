"""lidar-racing: a car with a LiDAR on a closed track whose surface patches change its dynamics.

| id | gym id | observation | action | modes |
|----|--------|-------------|--------|-------|
| ``lidar-racing`` | ``modebench/LidarRacing-v0`` | Box((n_rays + 5,)) | Box(-1, 1, (2,)) | 4 surfaces |

Modes: ``asphalt``, ``gravel``, ``ice``, ``mud``.

Track: a closed loop of straight pieces and left/right circular arcs (radii 12-30 m), 8 m wide,
walled on both sides. ``layout_seed`` draws the arcs (angles, radii, turn directions; one full
counter-clockwise turn overall), then the straights' lengths are solved (least change from drawn
lengths) so that the loop closes; a layout whose walls would come near another part of the track
is redrawn. Along its centreline the track is cut into surface patches whose surfaces (each
surface once per shuffled round, never twice in a row) and lengths (25-70 m, times 1.6 / 1.2 /
0.7 / 1.0 for asphalt / gravel / ice / mud, so that the time spent on each comes out similar) are
drawn from the same seed; where a surface lies differs between layouts.

Car: a kinematic bicycle (wheelbase 2.5 m, steering up to 0.5 rad), ``dt = 0.05`` s, speed in
[0, 20] m/s (no reversing). Yaw rate: the kinematic ``v tan(delta) / L`` squashed by a smooth
tyre saturation, ``omega = omega_max tanh(omega_kin / omega_max)`` with ``omega_max = mu g / v``,
so ``|v * omega| < mu * g``. Longitudinal acceleration: ``min(8 throttle, mu g)`` when
accelerating, ``max(6.8 throttle, -mu g)`` when braking, minus the surface's rolling resistance
``c_roll`` and an aerodynamic ``0.01 v``, plus Gaussian noise (``noise`` m/s^2; a tenth of it
on the yaw rate).

Action: ``[throttle, steering]`` in [-1, 1]; negative throttle brakes.

Observation (no absolute position):

| index | entry |
|-------|-------|
| 0 .. n_rays-1 | LiDAR ranges (m), rays evenly from -90 to +90 degrees about the heading |
| n_rays | speed (m/s) |
| n_rays+1 | yaw rate (rad/s) |
| n_rays+2, +3 | accelerometer: longitudinal and lateral acceleration over the last step (m/s^2) |
| n_rays+4 | centreline progress made during the last step (m) |

The LiDAR has ``n_rays`` (default 16) rays of range 20 m, cast with pymunk ``segment_query_first``
against the wall segments. The progress entry is in the observation so that
``reward_fn(obs, action, next_obs)`` equals the reward of ``step`` exactly; it is a velocity along
the track, not a position. ``reset`` places the car and advances it one step with neutral throttle
and the track's curvature as steering, so the first observation's speed, yaw-rate, accelerometer
and progress entries mean what they mean after any step. ``env.dynamics_dims`` names the entries
of the car's dynamic state (speed, yaw rate).

Modes (``info["mode"]``: the surface under the car when the action is taken). Net longitudinal
acceleration (m/s^2, before aerodynamic drag) at throttle -1 / -0.5 / 0 / 0.5 / 1:

| mode | mu | c_roll | net acceleration | lateral acceleration limit |
|------|----|--------|------------------|----------------------------|
| ``asphalt`` | 1.0 | 0.6 | -7.4 / -4.0 / -0.6 / 3.4 / 7.4 | 9.8 |
| ``gravel`` | 0.7 | 1.8 | -8.6 / -5.2 / -1.8 / 2.2 / 5.07 | 6.9 |
| ``ice`` | 0.11 | 0.0 | -1.08 / -1.08 / 0 / 1.08 / 1.08 | 1.08 |
| ``mud`` | 0.42 | 2.4 | -6.52 / -5.8 / -2.4 / 1.6 / 1.72 | 4.1 |

The parameters are chosen so that no two surfaces share a net acceleration at any of the behaviour
policy's pedal positions, not even at different positions (closest pair 0.48 m/s^2, 0.024 m/s of
speed in a step), so a single transition tells the surfaces apart.

The curve type under the car (``straight``, ``left``, ``right``) is not a mode: it does not change
the dynamics, only the LiDAR pattern. It is the secondary label ``info["segment"]`` (0, 1, 2) at
reset and every step.

Task: reward = centreline progress (m) during the step, the observation's last entry. Coming
within 1.05 m of a wall as the LiDAR measures it (minimum range < 1.05) terminates; a step moves
the car at most 1 m, so it cannot pass through a wall between two scans.

Variants: offline ``layout-0`` ... ``layout-7`` (``layout_seed`` 0-7, all four surfaces); held-out
active ``active-100`` (``layout_seed`` 100, surfaces asphalt, gravel, ice). Eight offline layouts
rather than four, so that a classifier trained on them cannot lean on the LiDAR pattern of the
places where a surface happens to lie. Each reset starts the car at a random point of the track,
up to 1.5 m off the centreline, at a random safe speed, so short episodes cover every patch.

Behaviour policy (privileged state): pure pursuit of the centreline plus a slowly wandering lateral
offset (up to 2 m), with Gaussian steering noise, and a speed target that respects the grip of the
surfaces and curves ahead. The throttle takes the pedal positions -1, -0.5, 0, 0.5, 1: a
proportional speed controller rounded stochastically to them, and now and then a random position.
Cruise speed, exploration, noise and caution are drawn per episode.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from scipy.spatial import cKDTree

MODE_NAMES = ("asphalt", "gravel", "ice", "mud")
SEGMENT_NAMES = ("straight", "left", "right")
# Surface parameters in MODE_NAMES order: friction coefficient and rolling resistance (m/s^2).
MU = (1.0, 0.7, 0.11, 0.42)
C_ROLL = (0.6, 1.8, 0.0, 2.4)
AERO_DRAG = 0.01  # 1/s, the same on every surface
# Patch lengths per surface, longer where the car drives faster, so time shares come out similar.
PATCH_SCALE = (1.6, 1.2, 0.7, 1.0)

G = 9.81
DT = 0.05
WHEELBASE = 2.5
MAX_STEER = 0.5
MAX_ACCEL = 8.0
MAX_BRAKE = 6.8
MAX_SPEED = 20.0
TRACK_WIDTH = 8.0
LIDAR_RANGE = 20.0
HIT_DISTANCE = 1.05  # > MAX_SPEED * DT, so a wall cannot be crossed within one step
MAX_YAW_RATE = MAX_SPEED * math.tan(MAX_STEER) / WHEELBASE
MAX_IMU = 15.0  # m/s^2, bound of the accelerometer entries

TWO_PI = 2.0 * math.pi
PEDAL = (-1.0, -0.5, 0.0, 0.5, 1.0)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % TWO_PI - math.pi


@dataclass(frozen=True)
class Piece:
    """One track piece: a straight (kappa = 0) or an arc of signed curvature kappa."""

    s0: float
    length: float
    x0: float
    y0: float
    h0: float
    kappa: float

    @property
    def segment(self) -> int:
        return 0 if self.kappa == 0.0 else (1 if self.kappa > 0 else 2)


class Track:
    """A closed track generated from a seed, with surface patches and pymunk wall segments."""

    def __init__(self, seed: int, surfaces: tuple[int, ...]) -> None:
        rng = np.random.default_rng(seed)
        self.pieces = self._generate(rng)
        self.length = self.pieces[-1].s0 + self.pieces[-1].length
        self._starts = [p.s0 for p in self.pieces]
        self.patch_starts, self.patch_surfaces = self._patches(rng, surfaces)
        self.space = pymunk.Space()
        self.walls = self._walls()
        self.space.add(*[pymunk.Segment(self.space.static_body, a, b, 0.0) for a, b in self.walls])

    @staticmethod
    def _generate(rng: np.random.Generator) -> list[Piece]:
        hw = TRACK_WIDTH / 2
        for _ in range(1000):
            n = int(rng.integers(6, 11))
            left = rng.random(n) < 0.7
            left[0] = True
            if left.all():
                left[int(rng.integers(1, n))] = False
            mags = rng.uniform(math.radians(30), math.radians(110), n)
            # Scale the left turns so that the loop turns exactly once counter-clockwise.
            scale = (TWO_PI + mags[~left].sum()) / mags[left].sum()
            mags[left] *= scale
            if mags.max() > math.radians(160):
                continue
            sweeps = np.where(left, mags, -mags)
            radii = rng.uniform(12.0, 30.0, n)
            kappas = np.where(left, 1.0, -1.0) / radii
            headings = np.concatenate([[0.0], np.cumsum(sweeps)[:-1]])
            # Arc i follows straight i; its start heading is headings[i].
            h_end = headings + sweeps
            arc_disp = np.stack([(np.sin(h_end) - np.sin(headings)) / kappas,
                                 (np.cos(headings) - np.cos(h_end)) / kappas])
            a = np.stack([np.cos(headings), np.sin(headings)])
            lengths0 = rng.uniform(10.0, 60.0, n)
            # Least-change straight lengths that close the loop: a @ L = -sum(arc_disp).
            resid = -arc_disp.sum(axis=1) - a @ lengths0
            lengths = lengths0 + a.T @ np.linalg.solve(a @ a.T, resid)
            if lengths.min() < 5.0:
                continue
            pieces: list[Piece] = []
            s, x, y = 0.0, 0.0, 0.0
            for i in range(n):
                h = float(headings[i])
                pieces.append(Piece(s, float(lengths[i]), x, y, h, 0.0))
                s += float(lengths[i])
                x += float(lengths[i]) * math.cos(h)
                y += float(lengths[i]) * math.sin(h)
                arc_len = float(abs(sweeps[i]) * radii[i])
                pieces.append(Piece(s, arc_len, x, y, h, float(kappas[i])))
                s += arc_len
                x += float(arc_disp[0, i])
                y += float(arc_disp[1, i])
            track_len = s
            if not 250.0 <= track_len <= 900.0:
                continue
            ss = np.arange(0.0, track_len, 1.0)
            xy, _ = _pose_at(pieces, ss)
            # Walls of different parts of the loop must not touch: centreline points closer than
            # a track width plus a margin must be neighbours along the track.
            pairs = cKDTree(xy).query_pairs(TRACK_WIDTH + hw, output_type="ndarray")
            gap = np.abs(ss[pairs[:, 0]] - ss[pairs[:, 1]])
            gap = np.minimum(gap, track_len - gap)
            if len(pairs) and gap.max() > 30.0:
                continue
            return pieces
        raise RuntimeError("could not generate a track")  # pragma: no cover

    def _patches(self, rng: np.random.Generator, surfaces: tuple[int, ...]) -> tuple[list[float], list[int]]:
        starts: list[float] = []
        kinds: list[int] = []
        s = 0.0
        while s < self.length - 25.0 or len(kinds) < 2 * len(surfaces):
            # Each surface once per shuffled round, never twice in a row.
            order = list(rng.permutation(surfaces))
            if kinds and len(order) > 1 and order[0] == kinds[-1]:
                order.append(order.pop(0))
            for k in order:
                starts.append(s)
                kinds.append(int(k))
                s += float(rng.uniform(25.0, 70.0)) * PATCH_SCALE[k]
        # Rescale patch starts so that the patches exactly tile the loop.
        scale = self.length / s
        starts = [v * scale for v in starts]
        while len(kinds) > 2 and kinds[-1] == kinds[0]:  # the loop closes: merge into the previous patch
            starts.pop()
            kinds.pop()
        return starts, kinds

    def _walls(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        hw = TRACK_WIDTH / 2
        walls = []
        for p in self.pieces:
            n_seg = 1 if p.kappa == 0.0 else max(2, int(math.ceil(abs(p.kappa) * p.length / math.radians(5))))
            ss = p.s0 + np.linspace(0.0, p.length, n_seg + 1)
            xy, h = _pose_at([p], ss)
            normal = np.stack([-np.sin(h), np.cos(h)], axis=1)
            for side in (hw, -hw):
                pts = xy + side * normal
                walls += [(tuple(pts[i]), tuple(pts[i + 1])) for i in range(n_seg)]
        return walls

    def surface_at(self, s: float) -> int:
        return self.patch_surfaces[bisect.bisect_right(self.patch_starts, s % self.length) - 1]

    def piece_at(self, s: float) -> int:
        return bisect.bisect_right(self._starts, s % self.length) - 1

    def pose_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centreline points (N, 2) and headings (N,) at arc lengths s (N,)."""
        return _pose_at(self.pieces, np.asarray(s, dtype=np.float64) % self.length)

    def project(self, x: float, y: float, idx: int) -> tuple[int, float, float, float]:
        """Nearest centreline point to (x, y), searching from piece ``idx``.

        Returns (piece index, arc length s, lateral offset e (left positive), track heading).
        Valid while the car stays on the track near piece ``idx``, which the walls ensure.
        """
        n = len(self.pieces)
        for _ in range(n):
            p = self.pieces[idx]
            dx, dy = x - p.x0, y - p.y0
            c, s_ = math.cos(p.h0), math.sin(p.h0)
            if p.kappa == 0.0:
                t = dx * c + dy * s_
                e = -dx * s_ + dy * c
                heading = p.h0
            else:
                r = 1.0 / p.kappa  # signed: centre to the left for left arcs
                cx, cy = -r * s_, r * c  # centre relative to the piece start
                rx, ry = dx - cx, dy - cy
                ang = math.atan2(ry, rx) - math.atan2(-cy, -cx)
                t = _wrap(ang) * r
                dist = math.hypot(rx, ry)
                e = abs(r) - dist if p.kappa > 0 else dist - abs(r)
                heading = p.h0 + p.kappa * t
            if t > p.length:
                idx = (idx + 1) % n
            elif t < 0.0:
                idx = (idx - 1) % n
            else:
                break
        return idx, (p.s0 + t) % self.length, e, heading


def _pose_at(pieces: list[Piece], s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    starts = np.array([p.s0 for p in pieces])
    idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(pieces) - 1)
    x0 = np.array([p.x0 for p in pieces])[idx]
    y0 = np.array([p.y0 for p in pieces])[idx]
    h0 = np.array([p.h0 for p in pieces])[idx]
    k = np.array([p.kappa for p in pieces])[idx]
    t = s - starts[idx]
    h = h0 + k * t
    straight = k == 0.0
    safe_k = np.where(straight, 1.0, k)
    x = np.where(straight, x0 + t * np.cos(h0), x0 + (np.sin(h) - np.sin(h0)) / safe_k)
    y = np.where(straight, y0 + t * np.sin(h0), y0 + (np.cos(h0) - np.cos(h)) / safe_k)
    return np.stack([x, y], axis=1), h


class LidarRacingEnv(gym.Env):
    """Car with a LiDAR on a walled track with surface patches; ``info["mode"]`` = surface."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    mode_names = MODE_NAMES
    segment_names = SEGMENT_NAMES

    def __init__(self, layout_seed: int = 0, surfaces: tuple[str, ...] | None = None, n_rays: int = 16,
                 noise: float = 0.05, render_mode: str | None = None) -> None:
        if n_rays < 2:
            raise ValueError("n_rays must be at least 2")
        names = tuple(surfaces) if surfaces is not None else MODE_NAMES
        unknown = set(names) - set(MODE_NAMES)
        if unknown or len(names) < 2:
            raise ValueError(f"surfaces must be at least two of {MODE_NAMES}, got {names}")
        self.layout_seed = layout_seed
        self.surfaces = names
        self.n_rays = n_rays
        self.noise = noise
        # Observation entries of the car's dynamic state (speed, yaw rate); the LiDAR entries change
        # with the geometry in the same way on every surface.
        self.dynamics_dims = (n_rays, n_rays + 1)
        self.render_mode = render_mode
        self.track = Track(layout_seed, tuple(MODE_NAMES.index(n) for n in names))
        self._angles = [math.radians(a) for a in np.linspace(-90.0, 90.0, n_rays)]
        self._filter = pymunk.ShapeFilter()
        step_len = MAX_SPEED * DT
        low = [0.0] * n_rays + [0.0, -MAX_YAW_RATE, -MAX_IMU, -MAX_IMU, -step_len]
        high = [LIDAR_RANGE] * n_rays + [MAX_SPEED, MAX_YAW_RATE, MAX_IMU, MAX_IMU, step_len]
        self.observation_space = gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32))
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        # Privileged state (the behaviour policy and render read it).
        self.x = self.y = self.heading = self.speed = self.yaw_rate = 0.0
        self.accel_long = self.accel_lat = 0.0
        self.s = self.lateral = self.track_heading = 0.0
        self.piece = 0
        self._background: np.ndarray | None = None

    # --- dynamics -------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        s = float(rng.uniform(0.0, self.track.length))
        (xy,), (h,) = self.track.pose_at(np.array([s]))
        offset = float(rng.uniform(-1.5, 1.5))
        self.x = float(xy[0] - offset * math.sin(h))
        self.y = float(xy[1] + offset * math.cos(h))
        self.heading = float(h + rng.uniform(-0.15, 0.15))
        surface = self.track.surface_at(s)
        self.speed = float(rng.uniform(0.0, min(8.0, math.sqrt(0.5 * MU[surface] * G * 12.0))))
        self.yaw_rate = 0.0
        self.piece, self.s, self.lateral, self.track_heading = self.track.project(
            self.x, self.y, self.track.piece_at(s))
        # One step with neutral throttle and the track's curvature as steering, so that the first
        # observation's speed, yaw rate and progress entries mean what they mean after any step.
        kappa = self.track.pieces[self.piece].kappa
        progress = self._advance(0.0, math.atan(kappa * WHEELBASE))
        return self._obs(progress), self._info()

    def step(self, action):
        throttle = min(max(float(action[0]), -1.0), 1.0)
        steer = min(max(float(action[1]), -1.0), 1.0) * MAX_STEER
        obs = self._obs(self._advance(throttle, steer))
        reward = float(obs[-1])
        terminated = bool(obs[: self.n_rays].min() < HIT_DISTANCE)
        return obs, reward, terminated, False, self._info()

    def _advance(self, throttle: float, steer: float) -> float:
        """Integrate one step on the surface under the car; returns the centreline progress."""
        m = self.track.surface_at(self.s)
        grip = MU[m] * G
        v = self.speed
        # Smooth tyre saturation: the kinematic yaw rate, squashed so that |v * omega| < mu * g.
        omega_max = grip / max(v, 1e-3)
        omega = omega_max * math.tanh(v * math.tan(steer) / WHEELBASE / omega_max)
        drive = min(MAX_ACCEL * throttle, grip) if throttle > 0.0 else max(MAX_BRAKE * throttle, -grip)
        accel = drive - C_ROLL[m] - AERO_DRAG * v
        noise = self.np_random.standard_normal(2) * self.noise
        heading_mid = self.heading + 0.5 * omega * DT
        self.x += v * math.cos(heading_mid) * DT
        self.y += v * math.sin(heading_mid) * DT
        self.heading = _wrap(self.heading + omega * DT)
        self.speed = min(max(v + (accel + float(noise[0])) * DT, 0.0), MAX_SPEED)
        self.yaw_rate = omega + 0.1 * float(noise[1])
        self.accel_long = (self.speed - v) / DT
        self.accel_lat = self.speed * self.yaw_rate
        s_old = self.s
        self.piece, self.s, self.lateral, self.track_heading = self.track.project(self.x, self.y, self.piece)
        half = 0.5 * self.track.length
        return (self.s - s_old + half) % self.track.length - half

    def _lidar(self) -> list[float]:
        query = self.track.space.segment_query_first
        x, y, h = self.x, self.y, self.heading
        out = []
        for a in self._angles:
            hit = query((x, y), (x + LIDAR_RANGE * math.cos(h + a), y + LIDAR_RANGE * math.sin(h + a)),
                        0.0, self._filter)
            out.append(LIDAR_RANGE if hit is None else hit.alpha * LIDAR_RANGE)
        return out

    def _obs(self, progress: float) -> np.ndarray:
        obs = np.array([*self._lidar(), self.speed, self.yaw_rate, self.accel_long, self.accel_lat, progress],
                       np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def _info(self) -> dict[str, int]:
        return {"mode": int(self.track.surface_at(self.s)), "segment": self.track.pieces[self.piece].segment}

    # --- model-based RL interface ---------------------------------------------------------------
    @staticmethod
    def reward_fn(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched reward, (N, D), (N, 2), (N, D) -> (N,): the progress entry of next_obs."""
        return np.asarray(next_obs, dtype=np.float64)[:, -1]

    def termination_fn(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Batched termination, (N,) bool: some LiDAR range of next_obs below the hit distance."""
        return np.asarray(next_obs)[:, : self.n_rays].min(axis=1) < HIT_DISTANCE

    # --- rendering ------------------------------------------------------------------------------
    def _world_to_px(self, xy: np.ndarray, size: int) -> np.ndarray:
        lo, hi = self._bounds
        scale = (size - 1) / float((hi - lo).max())
        px = (xy - lo) * scale
        return np.stack([size - 1 - px[:, 1], px[:, 0]], axis=1).round().astype(int).clip(0, size - 1)

    def _draw_background(self, size: int) -> np.ndarray:
        colours = np.array([(90, 90, 95), (190, 160, 110), (200, 235, 250), (110, 80, 50)], np.uint8)
        ss = np.arange(0.0, self.track.length, 0.25)
        xy, h = self.track.pose_at(ss)
        normal = np.stack([-np.sin(h), np.cos(h)], axis=1)
        margin = TRACK_WIDTH
        self._bounds = (xy.min(axis=0) - margin, xy.max(axis=0) + margin)
        img = np.full((size, size, 3), (60, 140, 60), np.uint8)
        kinds = np.array([self.track.surface_at(s) for s in ss])
        for off in np.linspace(-TRACK_WIDTH / 2, TRACK_WIDTH / 2, 17):
            px = self._world_to_px(xy + off * normal, size)
            img[px[:, 0], px[:, 1]] = colours[kinds]
        for a, b in self.track.walls:
            pts = np.linspace(a, b, max(2, int(math.dist(a, b) * 2)))
            px = self._world_to_px(pts, size)
            img[px[:, 0], px[:, 1]] = (240, 240, 240)
        return img

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        size = 256
        if self._background is None:
            self._background = self._draw_background(size)
        img = self._background.copy()
        ranges = self._lidar()
        for a, r in zip(self._angles, ranges, strict=True):
            ts = np.linspace(0.0, r, 20)[:, None]
            direction = np.array([math.cos(self.heading + a), math.sin(self.heading + a)])
            pts = np.array([self.x, self.y]) + ts * direction
            px = self._world_to_px(pts, size)
            img[px[:, 0], px[:, 1]] = (250, 220, 40)
        car = self._world_to_px(np.array([[self.x, self.y]]), size)[0]
        img[max(car[0] - 2, 0) : car[0] + 3, max(car[1] - 2, 0) : car[1] + 3] = (220, 30, 30)
        return img


def behaviour_policy(env: gym.Env, seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """Noisy pure pursuit of the centreline with a friction-aware speed target (privileged state).

    Cruise speed, exploration, steering noise and caution are drawn per episode, so throttle and
    steering cover their ranges and some episodes end at a wall.
    """
    car: LidarRacingEnv = env.unwrapped  # type: ignore[assignment]
    track = car.track
    rng = np.random.default_rng(seed)
    cruise = float(rng.uniform(6.0, 16.0))
    explore = float(rng.uniform(0.2, 0.5))
    steer_noise = float(rng.uniform(0.03, 0.25))
    caution = float(rng.uniform(0.45, 0.8))  # fraction of the grip the speed target plans to use
    lookahead = np.array([0.0, 5.0, 10.0, 20.0, 30.0, 45.0])
    offset = [0.0]

    def policy(obs: np.ndarray) -> np.ndarray:
        s, v = car.s, car.speed
        grip_here = MU[track.surface_at(s)] * G
        target = cruise
        for d in lookahead:
            sd = s + d
            p = track.pieces[track.piece_at(sd)]
            grip = MU[track.surface_at(sd)] * G
            v_curve = math.sqrt(caution * grip / abs(p.kappa)) if p.kappa else MAX_SPEED
            brake = caution * min(grip, grip_here)
            target = min(target, math.sqrt(v_curve**2 + 2.0 * brake * max(d - 3.0, 0.0)))
        # Pedal positions in steps of 0.5: stochastic rounding of a proportional speed controller
        # (so the speed still tracks the target) and now and then a random position.
        if rng.random() < explore:
            throttle = float(rng.choice(PEDAL))
        else:
            desired = min(max(0.5 * (target - v), -1.0), 1.0) * 2.0
            low = math.floor(desired)
            throttle = 0.5 * (low + (rng.random() < desired - low))
        offset[0] = 0.97 * offset[0] + 0.2 * rng.standard_normal()
        offset[0] = min(max(offset[0], -2.0), 2.0)
        ld = max(5.0, 0.8 * v)
        (pt,), (h,) = track.pose_at(np.array([s + ld]))
        tx, ty = pt[0] - offset[0] * math.sin(h), pt[1] + offset[0] * math.cos(h)
        alpha = _wrap(math.atan2(ty - car.y, tx - car.x) - car.heading)
        steer = math.atan(2.0 * WHEELBASE * math.sin(alpha) / ld) / MAX_STEER
        steer += steer_noise * rng.standard_normal()
        return np.clip(np.array([throttle, steer], np.float32), -1.0, 1.0)

    return policy
