"""Smoother configuration (``configs/smoother.toml``; ``configs/smoother-sim.toml`` for
simulated drives), loaded into frozen dataclasses.

IMU noise densities are *effective* values for a VN-100 in a moving car: the datasheet's
white noise (gyro 6e-5 rad/s/√Hz, accel 1.4e-3 m/s²/√Hz) is swamped by engine and road
vibration (drive1: |accel| std 0.25 m/s² at 40 Hz while moving, i.e. ~0.04 m/s²/√Hz).
To set them from your own sensor: record 1-2 h at rest, compute the Allan deviation of each
axis; the white-noise density is the deviation at τ = 1 s (slope −½), the bias random walk
the value at the slope +½ part extrapolated to τ = 3 s; then inflate the white noise to the
vibration level seen while driving (the std of |accel| over 1 s windows divided by √rate).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from gnss_ins.config.baseline import (
    BaselineConfig,
)
from gnss_ins.config.common import StationaryConfig, dataclass_from_dict, read_toml


def span(lo: float, hi: float, **more: Any) -> dict[str, Any]:
    """Field metadata: the sane range of a number (a rate, σ or time constant outside it is
    a typo or a unit mistake, and 0 would divide by zero or allocate without bound).
    ``noise="part"`` in ``more`` makes a σ one of a noise group's (the part ``tune`` scales
    it in; :mod:`gnss_ins.smoother.groups` collects them)."""
    return {"min": lo, "max": hi, **more}


@dataclass(frozen=True)
class ImuNoise:
    gyro_noise_density_radps_rthz: float = field(
        default=2.0e-3, metadata=span(1e-7, 1.0, noise="imu_white")
    )
    accel_noise_density_mps2_rthz: float = field(
        default=0.04, metadata=span(1e-6, 10.0, noise="imu_white")
    )
    gyro_bias_walk_radps_rts: float = field(
        default=2.0e-5, metadata=span(1e-10, 0.1, noise="imu_walk")
    )
    accel_bias_walk_mps2_rts: float = field(
        default=5.0e-4, metadata=span(1e-9, 1.0, noise="imu_walk")
    )
    integration_sigma: float = field(default=1.0e-4, metadata=span(1e-10, 1.0))
    gyro_bias_prior_radps: float = field(default=5.0e-3, metadata=span(1e-7, 1.0))
    accel_bias_prior_mps2: float = field(default=0.2, metadata=span(1e-6, 10.0))
    # the accelerometer's scale error s per axis x, y, z (f = (1 + s) ⊙ f_m − b_a), prior
    # N(0, σ²). A 10-min car drive sees x and y only to 0.25-0.4 % (speed changes, turns):
    # with a loose prior (2 %) their estimates wander further than a VN-100's own error
    # (~0.1 %) and the relative 10 s error gets worse (benchmarks/default_model.py, 0.165 ->
    # 0.192 m on one car), hence 0.2 %. On z, f ≈ g throughout, so only b_z − s_z·g is seen
    # and the split between the two follows this σ and accel_bias_prior_mps2 (equal weight
    # at 0.02 and 0.2 m/s²: 0.02 · 9.8 ≈ 0.2).
    accel_scale_prior_sigma: tuple[float, float, float] = field(
        default=(0.002, 0.002, 0.02), metadata=span(1e-8, 0.5)
    )


@dataclass(frozen=True)
class GnssFactorConfig:
    # GNSS error = a first-order Gauss-Markov part (estimated, one 3-vector per fix) plus
    # white noise. Modelling the correlated part lets the IMU shape the trajectory where
    # a white-noise model would follow the fixes' wander.
    # Fixes of a lower GGA quality (0: no fix; NavSatFix status −1) or without a position
    # are left out and counted: the rule of gnss_ins.fixes, the baseline's too.
    min_fix_quality: int = 1
    # white part, per horizontal axis
    sigma_h_m: float = field(default=0.5, metadata=span(1e-3, 1e3, noise="gnss_white"))
    sigma_v_m: float = field(default=1.0, metadata=span(1e-3, 1e3, noise="gnss_white"))
    correlated: bool = True
    correlated_sigma_h_m: float = field(
        default=1.5, metadata=span(1e-3, 1e3, noise="gnss_gm_sigma")
    )
    correlated_sigma_v_m: float = field(
        default=3.0, metadata=span(1e-3, 1e3, noise="gnss_gm_sigma")
    )
    correlation_time_s: float = field(default=60.0, metadata=span(0.1, 1e6, noise="gnss_gm_tau"))
    # on the whitened residual norm
    huber_k: float = field(default=2.0, metadata=span(0.1, 1e3))
    # Gross errors (cold-start jumps, multipath): a fix whose horizontal residual, normalised
    # by its σ from the marginals (the residual's own for a fix used, the prediction's for
    # one left out), exceeds reject_sigma, and which is also farther than reject_min_m from
    # the predicted antenna, is left out; tested once the cost has nearly settled and at
    # each convergence, so a fix left out early comes back when it fits. 0: never.
    reject_sigma: float = field(default=5.0, metadata=span(0.0, 1e3))
    reject_min_m: float = field(default=3.0, metadata=span(0.0, 1e5))
    arm_prior_m: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata=span(-10.0, 10.0)
    )
    arm_prior_sigma_m: float = field(default=1.0, metadata=span(1e-3, 100.0))
    latency_prior_s: float = field(default=0.2, metadata=span(-2.0, 5.0))
    latency_prior_sigma_s: float = field(default=0.5, metadata=span(1e-4, 10.0))
    estimate_latency: bool = True
    estimate_arm: bool = True
    # Fixes faster than this are thinned to it (counted in the summary): a state per fix
    # at 20 Hz would leave one IMU sample pair per interval and an ill-conditioned solve.
    max_rate_hz: float = field(default=5.0, metadata=span(0.1, 50.0))


@dataclass(frozen=True)
class NhcConfig:
    enabled: bool = True
    sigma_lateral_mps: float = field(
        default=0.15, metadata=span(1e-4, 10.0, noise="nhc")
    )  # per sample
    sigma_vertical_mps: float = field(default=0.15, metadata=span(1e-4, 10.0, noise="nhc"))
    min_speed_mps: float = field(default=1.0, metadata=span(0.0, 100.0))
    # Also between states, at this rate (turns last seconds: x_c is seen through ω·x_c);
    # at or below the state rate, only at the states.
    rate_hz: float = field(default=5.0, metadata=span(0.0, 100.0))
    x_c_prior_m: float = field(default=0.0, metadata=span(-10.0, 10.0))
    x_c_prior_sigma_m: float = field(default=1.0, metadata=span(1e-3, 100.0))
    # The point the body pitches about, this far ahead of the rear axle (the vertical row:
    # the IMU's vertical velocity is its pitch rate × its distance ahead of that point). On
    # the road's grade alone the car pitches about the rear axle (0); on its springs about a
    # point between the axles. Held at the prior's mean unless estimate_pitch_centre.
    estimate_pitch_centre: bool = False
    pitch_centre_prior_m: float = field(default=0.0, metadata=span(-10.0, 10.0))
    pitch_centre_prior_sigma_m: float = field(default=1.5, metadata=span(1e-3, 100.0))
    mount_prior_sigma_deg: float = field(default=10.0, metadata=span(1e-3, 180.0))
    # The rear axle's slip outward of a turn, k × the lateral acceleration (k in s): a car's
    # is a few hundredths of a second; seen in turns taken at different speeds.
    rear_slip_prior_s: float = field(default=0.0, metadata=span(-1.0, 1.0))
    rear_slip_prior_sigma_s: float = field(default=0.02, metadata=span(1e-6, 10.0))


@dataclass(frozen=True)
class MagFactorConfig:
    enabled: bool = True
    sigma_deg: float = field(default=5.0, metadata=span(1e-3, 180.0, noise="mag"))
    # on the whitened residual
    cauchy_k: float = field(default=1.0, metadata=span(1e-3, 1e3))
    hard_iron_prior_sigma_t: float = field(default=5.0e-6, metadata=span(1e-10, 1e-2))
    # on the entries of the horizontal correction S
    soft_iron_prior_sigma: float = field(default=0.1, metadata=span(1e-5, 10.0))
    # Heading cannot see the soft iron's scale (a field k times stronger points the same way):
    # s_xx + s_yy, the scale of I + S to first order, is held at 0 with this σ, leaving the
    # shape (s_xx − s_yy, s_xy) to the data.
    soft_iron_scale_prior_sigma: float = 1.0e-3
    # With a calibration, σ = max(sigma_deg_floor, factor × its relative fit residual in
    # degrees) instead of sigma_deg.
    sigma_from_calibration: bool = True
    sigma_deg_floor: float = field(default=2.0, metadata=span(1e-3, 180.0, noise="mag"))
    sigma_calibration_factor: float = field(default=2.0, metadata=span(1e-3, 1e3, noise="mag"))
    # magnetometer samples averaged around each state
    average_s: float = field(default=0.5, metadata=span(1e-3, 60.0))


@dataclass(frozen=True)
class ZuptConfig:
    enabled: bool = True
    sigma_mps: float = field(default=0.02, metadata=span(1e-5, 10.0))
    # A state is at rest when the IMU says so and the GNSS displacement over this window
    # is slower than gnss_speed_max_mps.
    gnss_speed_window_s: float = field(default=4.0, metadata=span(0.1, 600.0))
    gnss_speed_max_mps: float = field(default=0.5, metadata=span(0.0, 100.0))


@dataclass(frozen=True)
class SolverConfig:
    # Levenberg-Marquardt on the whole drive (gnss_ins/smoother/solve.py), damped by
    # λ·diag(JᵀJ) (Marquardt: independent of every unknown's unit). It stops when an
    # accepted step lowers the cost by less than relative_tolerance (relative), or when the
    # scaled step max_j |δ_j|·√(JᵀJ)_jj (the step's effect on the whitened residuals) is
    # below step_tolerance, or when an undamped Gauss-Newton step would lower the cost by
    # less than gradient_tolerance (relative: the gradient is zero); it has stalled when no
    # step lowers the cost with the damping at lambda_max, and stops at max_iterations.
    max_iterations: int = field(default=40, metadata=span(1, 10_000))
    relative_tolerance: float = field(default=1.0e-5, metadata=span(1e-15, 1.0))
    step_tolerance: float = 1.0e-7
    gradient_tolerance: float = 1.0e-6
    # a warm start (another solve's solution: --noise auto's rounds) begins at lambda_min
    initial_lambda: float = field(default=1.0e-3, metadata=span(1e-15, 1e15))
    lambda_factor: float = 10.0  # λ × this after a rejected step, ÷ this after an accepted one
    # scaled (Marquardt) damping: a direction only a pair of unknowns together determines
    # has a curvature of ~1e-8 of its diagonal; λ must be far below it to take the step
    lambda_min: float = 1.0e-12
    lambda_max: float = 1.0e5
    # Gross GNSS errors are looked for once the relative decrease falls below this (and
    # again at convergence).
    reject_settle_tolerance: float = 1.0e-2
    # A weak prior on the first pose keeps the problem determinate before the first fix.
    first_pose_prior_sigma_rad: tuple[float, float, float] = (0.5, 0.5, 3.0)
    first_pose_prior_sigma_m: float = 30.0
    marginals: bool = True


@dataclass(frozen=True)
class NoiseConfig:
    # "config": every σ as written here; "auto": each factor group's σ (IMU, non-holonomic,
    # magnetometer, GNSS white, GNSS Gauss-Markov) scaled by variance components estimated
    # in the solve, and the Gauss-Markov correlation time by its likelihood
    # (gnss_ins/smoother/noise_auto.py; the default: the best estimate, README)
    mode: str = field(default="auto", metadata={"choices": ("config", "auto")})
    max_rounds: int = field(default=8, metadata=span(1, 20))  # solves to estimate the scales
    tolerance: float = field(default=0.05, metadata=span(1e-4, 1.0))  # relative: settled
    # true: "auto" also estimates the GNSS error's Gauss-Markov σ and correlation time (off
    # by default: on drive1 it leaves the white σ at its clip and the withheld fixes worse,
    # README); the time stays within these (warned when it ends at one): below a few
    # samples the correlated part is white noise, beyond the drive a random walk
    estimate_gauss_markov: bool = False
    correlation_time_min_s: float = field(default=5.0, metadata=span(0.1, 1e6))
    correlation_time_max_s: float = field(default=1200.0, metadata=span(0.1, 1e6))


@dataclass(frozen=True)
class SmootherConfig:
    # states at every fix, and at this rate where fixes are missing
    state_rate_hz: float = field(default=1.0, metadata=span(0.01, 50.0))
    # GPS course used for initial headings above this
    heading_anchor_speed_mps: float = field(default=3.0, metadata=span(0.0, 100.0))
    # IMU gaps longer than this are refused (no IMU constraint across them), naming where
    max_imu_gap_s: float = field(default=10.0, metadata=span(0.01, 600.0))
    imu: ImuNoise = field(default_factory=ImuNoise)
    gnss: GnssFactorConfig = field(default_factory=GnssFactorConfig)
    nhc: NhcConfig = field(default_factory=NhcConfig)
    mag: MagFactorConfig = field(default_factory=MagFactorConfig)
    zupt: ZuptConfig = field(default_factory=ZuptConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    stationary: StationaryConfig = field(default_factory=StationaryConfig)


def config_value(cfg: SmootherConfig, dotted: str) -> float:
    """The number at a dotted key (``"nhc.sigma_lateral_mps"``) of a smoother config."""
    section, leaf = dotted.split(".")
    return float(getattr(getattr(cfg, section), leaf))


def scaled_values(cfg: SmootherConfig, factors: Mapping[str, float]) -> SmootherConfig:
    """``cfg`` with the number at each dotted key multiplied by its factor (the one way
    ``tune`` and ``--noise auto`` change σ)."""
    changes: dict[str, dict[str, float]] = {}
    for dotted, f in factors.items():
        section, leaf = dotted.split(".")
        changes.setdefault(section, {})[leaf] = config_value(cfg, dotted) * f
    for section, values in changes.items():
        cfg = replace(cfg, **{section: replace(getattr(cfg, section), **values)})
    return cfg


def load_smoother_config(path: Path | None) -> SmootherConfig:
    """The smoother's own settings from a ``smooth`` config file (other sections ignored)."""
    return load_smooth_config(path).smoother


@dataclass(frozen=True)
class SmoothConfig(BaselineConfig, SmootherConfig):
    """Everything ``gnss-ins smooth`` uses, from its one ``--config`` file.

    The smoother's keys and sections (:class:`SmootherConfig`'s), then the baseline's
    (:class:`BaselineConfig`'s: the reader's ``[read]``, ``[calib]`` for ``--calib-from``,
    and the sections of the complementary baseline it runs for comparison, as in
    ``configs/baseline.toml``), inherited from both. ``[stationary]`` is shared by all. So
    ``configs/smoother.toml``, ``configs/smoother-sim.toml`` and ``configs/baseline.toml``
    are all valid here.
    """

    @property
    def smoother(self) -> SmootherConfig:
        return SmootherConfig(**{f.name: getattr(self, f.name) for f in fields(SmootherConfig)})

    @property
    def baseline(self) -> BaselineConfig:
        return BaselineConfig(**{f.name: getattr(self, f.name) for f in fields(BaselineConfig)})


def load_smooth_config(path: Path | None) -> SmoothConfig:
    """Load a ``smooth`` config file (None: the built-in defaults)."""
    return read_smooth_config(path)[0]


def read_smooth_config(path: Path | None) -> tuple[SmoothConfig, dict[str, Any]]:
    """A ``smooth`` config file loaded, with its TOML as written (which keys it sets: a
    default and a value written equal to it differ there); None: the defaults, ``{}``."""
    if path is None:
        return SmoothConfig(), {}
    data = read_toml(path)
    return dataclass_from_dict(SmoothConfig, data, str(path)), data


TRAJECTORY_RATE_HZ = 10.0
"""``smooth --rate`` default: trajectory.csv rows per second (the baseline's rate too)."""
