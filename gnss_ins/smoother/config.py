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

from dataclasses import dataclass, field
from pathlib import Path

from gnss_ins.config import StationaryConfig, dataclass_from_dict, read_toml


@dataclass(frozen=True)
class ImuNoise:
    gyro_noise_density_radps_rthz: float = 2.0e-3
    accel_noise_density_mps2_rthz: float = 0.04
    gyro_bias_walk_radps_rts: float = 2.0e-5
    accel_bias_walk_mps2_rts: float = 5.0e-4
    integration_sigma: float = 1.0e-4
    gyro_bias_prior_radps: float = 5.0e-3
    accel_bias_prior_mps2: float = 0.2


@dataclass(frozen=True)
class GnssFactorConfig:
    # GNSS error = a first-order Gauss-Markov part (estimated, one 3-vector per fix) plus
    # white noise. Modelling the correlated part lets the IMU shape the trajectory where
    # a white-noise model would follow the fixes' wander.
    # Fixes of a lower GGA quality (0: no fix; NavSatFix status −1) or without a position
    # are left out and counted: the rule of gnss_ins.fixes, the baseline's too.
    min_fix_quality: int = 1
    sigma_h_m: float = 0.5  # white part, per horizontal axis
    sigma_v_m: float = 1.0
    correlated: bool = True
    correlated_sigma_h_m: float = 1.5
    correlated_sigma_v_m: float = 3.0
    correlation_time_s: float = 60.0
    huber_k: float = 2.0  # on the whitened residual norm
    # Fixes farther than this from the predicted antenna are left out inside the solve
    # (cold-start jumps, multipath) once the cost has nearly settled; 0: never.
    reject_m: float = 15.0
    arm_prior_m: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata={"signed": True}
    )
    arm_prior_sigma_m: float = 1.0
    latency_prior_s: float = 0.2
    latency_prior_sigma_s: float = 0.5
    estimate_latency: bool = True
    estimate_arm: bool = True


@dataclass(frozen=True)
class NhcConfig:
    enabled: bool = True
    sigma_lateral_mps: float = 0.15  # per sample (at rate_hz)
    sigma_vertical_mps: float = 0.15
    min_speed_mps: float = 1.0
    # Also between states, at this rate (turns last seconds: x_c is seen through ω·x_c);
    # at or below the state rate, only at the states.
    rate_hz: float = 5.0
    x_c_prior_m: float = field(default=0.0, metadata={"signed": True})
    x_c_prior_sigma_m: float = 1.0
    mount_prior_sigma_deg: float = 10.0


@dataclass(frozen=True)
class MagFactorConfig:
    enabled: bool = True
    sigma_deg: float = 5.0
    cauchy_k: float = 1.0  # on the whitened residual
    hard_iron_prior_sigma_t: float = 5.0e-6
    soft_iron_prior_sigma: float = 0.1  # on the entries of the horizontal correction S
    # Heading cannot see the soft iron's scale (a field k times stronger points the same way):
    # s_xx + s_yy, the scale of I + S to first order, is held at 0 with this σ, leaving the
    # shape (s_xx − s_yy, s_xy) to the data.
    soft_iron_scale_prior_sigma: float = 1.0e-3
    # With a calibration, σ = max(sigma_deg_floor, factor × its relative fit residual in
    # degrees) instead of sigma_deg.
    sigma_from_calibration: bool = True
    sigma_deg_floor: float = 2.0
    sigma_calibration_factor: float = 2.0
    average_s: float = 0.5  # magnetometer samples averaged around each state


@dataclass(frozen=True)
class ZuptConfig:
    enabled: bool = True
    sigma_mps: float = 0.02
    # A state is at rest when the IMU says so and the GNSS displacement over this window
    # is slower than gnss_speed_max_mps.
    gnss_speed_window_s: float = 4.0
    gnss_speed_max_mps: float = 0.5


@dataclass(frozen=True)
class SolverConfig:
    # Levenberg-Marquardt on the whole drive (gnss_ins/smoother/solve.py). It stops when an
    # accepted step lowers the cost by less than relative_tolerance (relative), or moves no
    # variable by more than step_tolerance (tangent units: rad, m, m/s, ...), or when the
    # linear model predicts a relative decrease below gradient_tolerance (the gradient is
    # zero to numerical precision); it has stalled when no step lowers the cost with the
    # damping at lambda_max, and stops at max_iterations.
    max_iterations: int = 40
    relative_tolerance: float = 1.0e-5
    step_tolerance: float = 1.0e-7
    gradient_tolerance: float = 1.0e-6
    initial_lambda: float = 1.0e-3
    lambda_factor: float = 10.0  # λ × this after a rejected step, ÷ this after an accepted one
    lambda_min: float = 1.0e-7
    lambda_max: float = 1.0e5
    # Gross GNSS errors are looked for once the relative decrease falls below this (and
    # again at convergence).
    reject_settle_tolerance: float = 1.0e-2
    # A weak prior on the first pose keeps the problem determinate before the first fix.
    first_pose_prior_sigma_rad: tuple[float, float, float] = (0.5, 0.5, 3.0)
    first_pose_prior_sigma_m: float = 30.0
    marginals: bool = True


@dataclass(frozen=True)
class SmootherConfig:
    state_rate_hz: float = 1.0  # states at every fix, and at this rate where fixes are missing
    heading_anchor_speed_mps: float = 3.0  # GPS course used for initial headings above this
    imu: ImuNoise = field(default_factory=ImuNoise)
    gnss: GnssFactorConfig = field(default_factory=GnssFactorConfig)
    nhc: NhcConfig = field(default_factory=NhcConfig)
    mag: MagFactorConfig = field(default_factory=MagFactorConfig)
    zupt: ZuptConfig = field(default_factory=ZuptConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    stationary: StationaryConfig = field(default_factory=StationaryConfig)


def load_smoother_config(path: Path | None) -> SmootherConfig:
    if path is None:
        return SmootherConfig()
    return dataclass_from_dict(SmootherConfig, read_toml(path), str(path))


TRAJECTORY_RATE_HZ = 10.0
"""``smooth --rate`` default: trajectory.csv rows per second (the baseline's rate too)."""
