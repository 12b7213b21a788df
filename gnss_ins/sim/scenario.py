"""Scenarios: the path the car's centre of rotation follows, and its speed over time.

A path is a list of segments along arc length σ, each with a curvature profile κ(σ) (left
turns positive). Curves enter and leave on raised-cosine curvature ramps,
κ = κ₀ sin²(πu / 2L_r), so yaw rate and its derivative are continuous. A speed plan is a
list of time phases: holds (constant speed, possibly 0) and raised-cosine ramps
s(τ) = v₀ + (v₁ − v₀)(1 − cos πτ/T)/2, so acceleration is continuous and zero at both ends.
Everything is analytic in t: position is the only quantity integrated numerically (in
:mod:`gnss_ins.sim.kinematics`).

Scenarios:
    circles: stand still, drive a straight lead-in, N circles of ``radius_m`` (as many as
        the duration allows), a lead-out, stop.
    city: loops around blocks (straights and 90° turns, speeds up to ``speed_max_mps``,
        random stops at intersections), each loop closing on its start.
    static: parked for the whole duration (a stationary recording for ``gnss-ins allan``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.sim import SimConfig
from gnss_ins.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Segment:
    """One path piece: curvature ramps up over ``ramp_m``, holds ``k0`` over ``hold_m``,
    ramps down over ``ramp_m`` (a straight has k0 = 0)."""

    k0: float  # peak curvature, 1/m (left positive)
    ramp_m: float
    hold_m: float

    @property
    def length_m(self) -> float:
        return 2 * self.ramp_m + self.hold_m

    @property
    def angle_rad(self) -> float:
        return self.k0 * (self.ramp_m + self.hold_m)


def straight(length_m: float) -> Segment:
    return Segment(0.0, 0.0, length_m)


def curve(angle_rad: float, radius_m: float, ramp_m: float) -> Segment:
    """A curve turning ``angle_rad`` (left positive) at peak curvature 1/radius."""
    k0 = np.sign(angle_rad) / radius_m
    hold = abs(angle_rad) * radius_m - ramp_m
    if hold < -1e-9:
        raise ConfigError(
            f"a {np.degrees(angle_rad):.0f}° curve of radius {radius_m} m is "
            f"shorter than its ramps ({ramp_m} m); use a larger radius"
        )
    return Segment(float(k0), ramp_m, max(hold, 0.0))


@dataclass(frozen=True)
class Path:
    """Segments laid end to end; vectorised curvature and heading at arc length σ."""

    segments: tuple[Segment, ...]
    heading0_rad: float  # ENU yaw at σ = 0

    def __post_init__(self) -> None:
        lengths = np.array([s.length_m for s in self.segments])
        object.__setattr__(self, "_start", np.concatenate([[0.0], np.cumsum(lengths)]))
        angles = np.array([s.angle_rad for s in self.segments])
        object.__setattr__(
            self, "_psi0", self.heading0_rad + np.concatenate([[0.0], np.cumsum(angles)])
        )
        object.__setattr__(
            self, "_seg", np.array([[s.k0, s.ramp_m, s.hold_m] for s in self.segments])
        )

    @property
    def length_m(self) -> float:
        return float(self._start[-1])  # type: ignore[attr-defined]

    def evaluate(self, sigma: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(ψ ENU yaw rad, κ 1/m, dκ/dσ 1/m²) at arc lengths σ (clipped to the path)."""
        start: FloatArray = self._start  # type: ignore[attr-defined]
        psi0: FloatArray = self._psi0  # type: ignore[attr-defined]
        seg: FloatArray = self._seg  # type: ignore[attr-defined]
        s = np.clip(np.asarray(sigma, dtype=np.float64), 0.0, self.length_m)
        i = np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(self.segments) - 1)
        k0, lr, lh = seg[i, 0], seg[i, 1], seg[i, 2]
        u = s - start[i]
        psi = psi0[i].copy()
        kappa = np.zeros_like(s)
        dkappa = np.zeros_like(s)
        safe_lr = np.where(lr > 0, lr, 1.0)
        up = (u < lr) & (lr > 0)
        hold = (u >= lr) & (u < lr + lh)
        down = u >= lr + lh
        # ramp up: κ = k0 sin²(πu/2Lr); ∫κ = k0 (u/2 − Lr/2π sin(πu/Lr))
        kappa[up] = k0[up] * np.sin(np.pi * u[up] / (2 * safe_lr[up])) ** 2
        dkappa[up] = k0[up] * np.pi / (2 * safe_lr[up]) * np.sin(np.pi * u[up] / safe_lr[up])
        psi[up] += k0[up] * (
            u[up] / 2 - safe_lr[up] / (2 * np.pi) * np.sin(np.pi * u[up] / safe_lr[up])
        )
        kappa[hold] = k0[hold]
        psi[hold] += k0[hold] * (lr[hold] / 2 + (u[hold] - lr[hold]))
        w = u[down] - lr[down] - lh[down]
        lrd = safe_lr[down]
        has = lr[down] > 0
        kappa[down] = np.where(has, k0[down] * np.cos(np.pi * w / (2 * lrd)) ** 2, 0.0)
        dkappa[down] = np.where(has, -k0[down] * np.pi / (2 * lrd) * np.sin(np.pi * w / lrd), 0.0)
        psi[down] += k0[down] * (
            lr[down] / 2
            + lh[down]
            + np.where(has, w / 2 + lrd / (2 * np.pi) * np.sin(np.pi * w / lrd), 0.0)
        )
        return psi, kappa, dkappa


@dataclass(frozen=True)
class SpeedPlan:
    """Time phases of speed: ramp from v0 to v1 over T (hold when v0 == v1)."""

    t0: FloatArray  # phase start times, s
    duration: FloatArray
    v0: FloatArray
    v1: FloatArray
    d0: FloatArray  # distance at phase start, m

    @property
    def end_s(self) -> float:
        return float(self.t0[-1] + self.duration[-1])

    def evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(σ distance m, s speed m/s, ṡ acceleration m/s²) at times t (s since start)."""
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.end_s)
        i = np.clip(np.searchsorted(self.t0, tt, side="right") - 1, 0, len(self.t0) - 1)
        tau = tt - self.t0[i]
        T, v0, dv = self.duration[i], self.v0[i], self.v1[i] - self.v0[i]
        x = np.pi * tau / T
        s = v0 + dv * (1 - np.cos(x)) / 2
        sdot = dv * np.pi / (2 * T) * np.sin(x)
        dist = self.d0[i] + v0 * tau + dv / 2 * (tau - T / np.pi * np.sin(x))
        return dist, s, sdot


class _Planner:
    """Builds a path and a matching speed plan segment by segment."""

    def __init__(self, accel_mps2: float) -> None:
        self.a = accel_mps2
        self.segments: list[Segment] = []
        self.phases: list[tuple[float, float, float]] = []  # (T, v0, v1)
        self.v = 0.0

    def hold(self, seconds: float) -> None:
        if seconds > 0:
            self.phases.append((seconds, self.v, self.v))

    def ramp(self, v1: float) -> float:
        """Change speed to v1 with peak acceleration ``a``; returns the distance used."""
        dv = v1 - self.v
        if abs(dv) < 1e-12:
            return 0.0
        T = np.pi * abs(dv) / (2 * self.a)
        self.phases.append((T, self.v, v1))
        d = (self.v + v1) / 2 * T
        self.v = v1
        return d

    def ramp_distance(self, v0: float, v1: float) -> float:
        return float(np.pi * abs(v1**2 - v0**2) / (4 * self.a))

    def cruise(self, distance_m: float) -> None:
        if distance_m > 1e-9:
            if self.v <= 0:
                raise ConfigError("internal: cannot cover distance at zero speed")
            self.phases.append((distance_m / self.v, self.v, self.v))

    def straight(
        self,
        length_m: float,
        v_cruise: float,
        v_out: float,
        stop_s: float = 0.0,
        launch_m: float = 0.0,
    ) -> None:
        """A straight: speed up to v_cruise, slow to v_out (or stop, wait, launch to v_out)."""
        self.segments.append(straight(length_m))
        end_v = 0.0 if stop_s > 0 else v_out
        run = length_m - (launch_m if stop_s > 0 else 0.0)
        v_in = self.v
        vmax2 = (4 * self.a * run / np.pi + v_in**2 + end_v**2) / 2
        vc = float(min(v_cruise, np.sqrt(max(vmax2, 0.0))))
        vc = max(vc, v_in, end_v)
        used = self.ramp(vc)
        down = self.ramp_distance(vc, end_v)
        self.cruise(run - used - down)
        self.ramp(end_v)
        if stop_s > 0:
            self.hold(stop_s)
            launch_a = np.pi * v_out**2 / (4 * launch_m) if launch_m > 0 else self.a
            saved, self.a = self.a, max(launch_a, 1e-6)
            self.ramp(v_out)
            self.a = saved

    def curve(self, seg: Segment) -> None:
        self.segments.append(seg)
        self.cruise(seg.length_m)

    def build(self, heading0_rad: float) -> tuple[Path, SpeedPlan]:
        T = np.array([p[0] for p in self.phases])
        v0 = np.array([p[1] for p in self.phases])
        v1 = np.array([p[2] for p in self.phases])
        t0 = np.concatenate([[0.0], np.cumsum(T)[:-1]])
        d0 = np.concatenate([[0.0], np.cumsum((v0 + v1) / 2 * T)[:-1]])
        return Path(tuple(self.segments), heading0_rad), SpeedPlan(t0, T, v0, v1, d0)


def _turn_offset(radius_m: float, ramp_m: float) -> float:
    """How far a 90° turn's path reaches along each street from the corner (by symmetry)."""
    seg = curve(np.pi / 2, radius_m, ramp_m)
    p = Path((seg,), 0.0)
    u = np.linspace(0.0, seg.length_m, 4001)
    psi, _, _ = p.evaluate(u)
    # Entering along +x from (0, 0) and leaving along +y, the streets meet at (x_end, 0); the
    # ramp profile is symmetric, so the turn reaches x_end along both streets.
    return float(np.trapezoid(np.cos(psi), u))


MIN_DRIVING_S = 5.0
"""The least a moving scenario drives after its stationary start (shorter: it never moves)."""


def check_long_enough(cfg: SimConfig) -> None:
    """Refuse a moving scenario whose duration leaves it less than :data:`MIN_DRIVING_S`
    after its stationary start (it would stand still, or could not be planned)."""
    sc = cfg.scenario
    need = sc.stationary_start_s + MIN_DRIVING_S
    if sc.kind != "static" and sc.duration_s < need:
        raise ConfigError(
            f"scenario.duration_s = {sc.duration_s:g} s (--duration) is too short for the "
            f"{sc.kind} scenario by {need - sc.duration_s:g} s: it stands still for its first "
            f"{sc.stationary_start_s:g} s (scenario.stationary_start_s) and drives at least "
            f"{MIN_DRIVING_S:g} s after that; give --duration {need:g} or more, or a shorter "
            "stationary start"
        )


def build_scenario(cfg: SimConfig) -> tuple[Path, SpeedPlan]:
    """The path and speed plan of the configured scenario (deterministic given the seed)."""
    sc = cfg.scenario
    heading0 = float(np.radians(90.0 - sc.start_heading_deg))
    pl = _Planner(sc.accel_mps2)
    if sc.kind == "static":
        pl.hold(sc.duration_s)
        pl.segments.append(straight(1.0))  # a path to stand on; the car never moves along it
        return pl.build(heading0)
    check_long_enough(cfg)
    pl.hold(sc.stationary_start_s)
    if sc.kind == "circles":
        c = sc.circles
        sign = 1.0 if c.direction == "left" else -1.0
        fixed = sc.stationary_start_s + sc.stationary_end_s
        fixed += 2 * (c.lead_in_m / c.speed_mps) + 2 * np.pi * c.speed_mps / (2 * sc.accel_mps2)
        lap_s = 2 * np.pi * c.radius_m / c.speed_mps
        laps = max(1.0, (sc.duration_s - fixed) / lap_s)
        pl.straight(c.lead_in_m, c.speed_mps, c.speed_mps)
        pl.curve(curve(sign * 2 * np.pi * laps, c.radius_m, c.ramp_m))
        pl.straight(c.lead_in_m, c.speed_mps, 0.0)
        pl.hold(sc.stationary_end_s)
        return pl.build(heading0)
    ci = sc.city
    rng = np.random.default_rng(sc.seed)
    ramp = np.pi / 2 * ci.turn_radius_m  # a 90° turn that is all ramp: κ peaks mid-turn
    offset = _turn_offset(ci.turn_radius_m, ramp)
    t_total = sc.stationary_start_s
    # The turns' speeds: one, or drawn from their own stream (the seed's blocks unchanged).
    rng_turn = np.random.default_rng([sc.seed, 1])
    varied = ci.turn_speed_max_mps > ci.turn_speed_mps
    while t_total < sc.duration_s:
        # A loop: E a1, (L) N b1, (R) E a2, (L) N b2, (L) W a1+a2, (L) S b1+b2, (L) back E.
        a1, a2, b1, b2 = rng.uniform(ci.block_min_m, ci.block_max_m, 4)
        edges = [a1 / 2, b1, a2, b2, a1 + a2, b1 + b2, a1 / 2]
        turns = [1, -1, 1, 1, 1, 1]
        for k, edge in enumerate(edges):
            first, last = k == 0, k == len(edges) - 1
            length = edge - (0 if first else offset) - (0 if last else offset)
            v_c = float(rng.uniform(ci.speed_min_mps, ci.speed_max_mps))
            stop = (not last) and rng.random() < ci.stop_probability
            stop_s = float(rng.uniform(ci.stop_min_s, ci.stop_max_s)) if stop else 0.0
            v_turn = ci.turn_speed_mps
            if varied and not last:
                v_turn = float(rng_turn.uniform(ci.turn_speed_mps, ci.turn_speed_max_mps))
            pl.straight(length, v_c, v_turn, stop_s, ci.launch_m)
            if not last:
                pl.curve(curve(turns[k] * np.pi / 2, ci.turn_radius_m, ramp))
        t_total = sum(p[0] for p in pl.phases)
    # finish: slow to a stop at the loop's start
    pl.straight(max(pl.v**2 * np.pi / (4 * sc.accel_mps2) + 1.0, 5.0), pl.v, 0.0)
    pl.hold(sc.stationary_end_s)
    return pl.build(heading0)
