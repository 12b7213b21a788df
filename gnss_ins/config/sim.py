"""Simulator configuration: ``configs/sim/*.toml`` loaded into frozen dataclasses.

Every field has a default; a scenario file sets what differs. Units are in the names;
vectors are body FLU (x forward, y left, z up) unless named otherwise. Noise densities are
continuous-time (per √Hz): the per-sample standard deviation is density·√rate.
Defaults are VN-100 datasheet-class values (``../shared/docs/SENSORS.md``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gnss_ins.config.common import dataclass_from_dict, read_toml

SIGNED: dict[str, Any] = {"signed": True}


def span(lo: float, hi: float) -> dict[str, Any]:
    """Field metadata: the sane range of a number (a rate or time constant of 0 divides by
    zero; a duration of 1e9 s allocates without bound)."""
    return {"min": lo, "max": hi}


Vec3 = tuple[float, float, float]
Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class CirclesConfig:
    radius_m: float = field(default=20.0, metadata=span(1.0, 10000.0))
    speed_mps: float = field(default=5.0, metadata=span(0.1, 100.0))
    # straight before and after the circles
    lead_in_m: float = field(default=30.0, metadata=span(0.0, 10000.0))
    # curvature ramp into and out of the circles
    ramp_m: float = field(default=10.0, metadata=span(0.1, 1000.0))
    direction: str = field(default="left", metadata={"choices": ("left", "right")})


@dataclass(frozen=True)
class CityConfig:
    block_min_m: float = field(default=60.0, metadata=span(5.0, 10000.0))
    block_max_m: float = field(default=220.0, metadata=span(5.0, 10000.0))
    speed_min_mps: float = field(default=8.0, metadata=span(0.1, 100.0))
    speed_max_mps: float = field(default=15.0, metadata=span(0.1, 100.0))
    turn_radius_m: float = field(default=10.0, metadata=span(1.0, 1000.0))
    turn_speed_mps: float = field(default=4.5, metadata=span(0.1, 100.0))
    # Above turn_speed_mps: each turn at a speed drawn uniformly between the two (its own
    # random stream: the blocks, cruise speeds and stops stay the seed's). 0 (or at most
    # turn_speed_mps): every turn at turn_speed_mps, so x_c and the rear-axle slip, seen only
    # as x_c − slip·speed in turns, cannot be told apart.
    turn_speed_max_mps: float = field(default=0.0, metadata=span(0.0, 100.0))
    stop_probability: float = field(default=0.4, metadata={"max": 1.0})
    stop_min_s: float = field(default=5.0, metadata=span(0.0, 3600.0))
    stop_max_s: float = field(default=25.0, metadata=span(0.0, 3600.0))
    # distance from a stop line to the turn
    launch_m: float = field(default=6.0, metadata=span(0.0, 1000.0))


@dataclass(frozen=True)
class ScenarioConfig:
    kind: str = field(default="circles", metadata={"choices": ("circles", "city", "static")})
    duration_s: float = field(default=150.0, metadata=span(1.0, 86400.0))
    seed: int = 1
    start_time_utc: str = "2024-03-24T18:00:00"
    start_lat_deg: float = field(default=42.3370, metadata=SIGNED)
    start_lon_deg: float = field(default=-71.0897, metadata=SIGNED)
    start_alt_m: float = field(default=10.0, metadata=SIGNED)
    start_heading_deg: float = field(default=90.0, metadata=SIGNED)  # true, clockwise
    stationary_start_s: float = field(default=10.0, metadata=span(0.0, 3600.0))
    stationary_end_s: float = field(default=5.0, metadata=span(0.0, 3600.0))
    # peak acceleration / deceleration of speed changes
    accel_mps2: float = field(default=1.2, metadata=span(0.01, 20.0))
    circles: CirclesConfig = field(default_factory=CirclesConfig)
    city: CityConfig = field(default_factory=CityConfig)


@dataclass(frozen=True)
class TerrainConfig:
    # road pitch amplitude (0: planar ground)
    grade_max_deg: float = field(default=0.0, metadata=span(0.0, 30.0))
    grade_wavelength_m: float = field(default=400.0, metadata=span(1.0, 100000.0))
    # body roll in turns, degrees per m/s²
    roll_per_lateral_accel_deg: float = field(default=0.0, metadata=span(0.0, 10.0))


@dataclass(frozen=True)
class VehicleConfig:
    x_c_m: float = field(default=0.30, metadata=SIGNED)  # IMU ahead of the centre of rotation
    imu_y_m: float = field(default=0.0, metadata=SIGNED)  # IMU left of the car's centre line
    imu_z_m: float = field(default=0.0, metadata=SIGNED)  # IMU above the rear axle
    body_p_antenna_m: Vec3 = field(default=(-0.40, 0.0, 0.90), metadata=SIGNED)  # car axes
    # Rear-axle slip (s): the rear tyres slide outward of a turn, the axle's lateral velocity
    # being rear_slip_s × the lateral acceleration (speed² × curvature); 0: no slip, the
    # centre of rotation moves straight ahead (gnss_ins.sim.kinematics). A few hundredths of
    # a second is a car's: 0.03 s is 13 cm/s at 4.5 m/s on a 10 m turn radius.
    rear_slip_s: float = field(default=0.0, metadata=span(0.0, 1.0))
    # Engine and road vibration felt by the IMU (per-sample std, per axis; oscillatory, so it
    # integrates to no velocity): the idle level at rest, rising linearly to the moving
    # level at vibration_full_speed_mps.
    # Measured on drive1: |accel| std over 1 s is 0.05 m/s² at rest, 0.25-0.28 when moving.
    vibration_idle_accel_mps2: float = field(default=0.04, metadata=span(0.0, 10.0))
    vibration_moving_accel_mps2: float = field(default=0.25, metadata=span(0.0, 10.0))
    vibration_idle_gyro_radps: float = field(default=0.002, metadata=span(0.0, 1.0))
    vibration_moving_gyro_radps: float = field(default=0.02, metadata=span(0.0, 1.0))
    vibration_full_speed_mps: float = field(default=5.0, metadata=span(0.01, 100.0))
    # The IMU's attitude in the car (its case need not sit square on the car's axes), as the
    # VN-100 states attitude: yaw clockwise seen from above, pitch nose-up, roll right side
    # down, 3-2-1, relative to the car's forward-left-up axes. car_R_imu = Rz(−yaw)·Ry(−pitch)
    # ·Rx(roll) in FLU (gnss_ins.conventions.car_R_imu_from_mounting). Real drive1's IMU
    # sits about 7° counter-clockwise of the car's axis (yaw ≈ −7).
    imu_mount_yaw_deg: float = field(default=0.0, metadata=SIGNED)
    imu_mount_pitch_deg: float = field(default=0.0, metadata=SIGNED)
    imu_mount_roll_deg: float = field(default=0.0, metadata=SIGNED)


@dataclass(frozen=True)
class ImuConfig:
    rate_hz: float = field(default=40.0, metadata=span(0.01, 2000.0))
    output_frame: str = field(default="frd", metadata={"choices": ("frd", "flu")})
    # 0.0035 °/s/√Hz
    gyro_noise_density_radps_rthz: float = field(default=6.1e-5, metadata=span(0.0, 1.0))
    # 0.14 mg/√Hz
    accel_noise_density_mps2_rthz: float = field(default=1.37e-3, metadata=span(0.0, 10.0))
    # turn-on bias, per axis
    gyro_bias_sigma_radps: float = field(default=1.0e-3, metadata=span(0.0, 1.0))
    accel_bias_sigma_mps2: float = field(default=0.02, metadata=span(0.0, 10.0))
    # bias random walk, per √s
    gyro_bias_walk_radps_rts: float = field(default=2.0e-6, metadata=span(0.0, 0.1))
    accel_bias_walk_mps2_rts: float = field(default=1.0e-4, metadata=span(0.0, 1.0))
    # Deterministic sensor errors, drawn once per seed: measured = (I + D + N)·true, D the
    # per-axis scale-factor errors (σ relative), N the axis non-orthogonality (σ per
    # off-diagonal entry, an angle). VN-100 class: scale 0.1 %, misalignment 0.05°.
    gyro_scale_sigma: float = 1.0e-3
    accel_scale_sigma: float = 1.0e-3
    gyro_misalignment_sigma_deg: float = 0.05
    accel_misalignment_sigma_deg: float = 0.05
    # In-range glitches: glitch_count single samples, each on one random axis, whose value
    # is replaced by ±glitch_accel_mps2 (inside the ±16 g range, so the range check keeps
    # them), or, when glitch_gyro_radps > 0, on a random axis of either sensor (a gyro
    # axis reads ±glitch_gyro_radps). Drawn from their own random stream: 0 glitches
    # leaves every other output unchanged. Listed in truth.json (imu_glitches).
    glitch_count: int = field(default=0, metadata=span(0, 100000))
    glitch_accel_mps2: float = field(default=140.0, metadata=span(0.0, 156.0))
    glitch_gyro_radps: float = field(default=0.0, metadata=span(0.0, 34.0))
    # A fixed accelerometer scale error per IMU axis (x, y, z; relative, 0.02 reads 2 %
    # high), added to the drawn D; kept by a noiseless run (it is not random).
    accel_scale_error: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=span(-0.5, 0.5))


@dataclass(frozen=True)
class MagConfig:
    unit: str = field(default="gauss", metadata={"choices": ("gauss", "tesla")})
    # 140 µG/√Hz
    noise_density_t_rthz: float = field(default=1.4e-8, metadata=span(0.0, 0.0001))
    hard_iron_t: Vec3 = field(default=(4.0e-6, -6.0e-6, 2.0e-6), metadata=SIGNED)
    soft_iron: Mat3 = field(
        default=((1.08, 0.05, 0.0), (0.05, 0.93, 0.0), (0.0, 0.0, 1.0)), metadata=SIGNED
    )
    # A car's slowly varying field error (currents of lights, fans and wipers, passing
    # traffic, steel in the road): a first-order Gauss-Markov vector in the sensor's axes,
    # added after the hard and soft iron. 0.1 µT is about 0.3° of heading at Boston's 20 µT.
    disturbance_sigma_t: float = 1.0e-7
    disturbance_time_s: float = 30.0


@dataclass(frozen=True)
class GnssConfig:
    rate_hz: float = field(default=1.0, metadata=span(0.01, 2000.0))
    # fix instant -> bag receive time
    latency_s: float = field(default=0.25, metadata=span(0.0, 5.0))
    latency_jitter_s: float = field(default=0.005, metadata=span(0.0, 1.0))
    # Gauss-Markov error, per horizontal axis
    correlated_sigma_h_m: float = field(default=1.5, metadata=span(0.0, 1000.0))
    correlated_sigma_v_m: float = field(default=3.0, metadata=span(0.0, 1000.0))
    correlation_time_s: float = field(default=60.0, metadata=span(0.1, 1000000.0))
    white_sigma_h_m: float = field(default=0.3, metadata=span(0.0, 1000.0))
    white_sigma_v_m: float = field(default=0.6, metadata=span(0.0, 1000.0))
    outlier_probability: float = field(default=0.01, metadata={"max": 1.0})
    outlier_min_m: float = field(default=15.0, metadata=span(0.0, 100000.0))
    outlier_max_m: float = field(default=40.0, metadata=span(0.0, 100000.0))
    # the receiver's first fixes are off by ...
    first_fix_count: int = field(default=3, metadata=span(0, 100000))
    first_fix_offset_m: Vec3 = field(default=(40.0, -50.0, 10.0), metadata=SIGNED)
    outages: tuple[tuple[float, float], ...] = ()  # (start_s, duration_s) windows, no fixes
    fix_quality: int = field(default=1, metadata={"max": 6})
    hdop_mean: float = field(default=1.1, metadata=span(0.1, 99.0))
    geoid_separation_m: float = field(default=-33.8, metadata=SIGNED)


@dataclass(frozen=True)
class AhrsConfig:
    # Gauss-Markov heading error of the sensor's own AHRS
    heading_sigma_deg: float = field(default=2.0, metadata=span(0.0, 180.0))
    heading_time_s: float = field(default=60.0, metadata=span(0.1, 1000000.0))
    heading_offset_deg: float = field(default=1.5, metadata=SIGNED)
    noise_deg: float = field(default=0.05, metadata=span(0.0, 180.0))


@dataclass(frozen=True)
class SimConfig:
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    mag: MagConfig = field(default_factory=MagConfig)
    gnss: GnssConfig = field(default_factory=GnssConfig)
    ahrs: AhrsConfig = field(default_factory=AhrsConfig)


CONFIGS_DIR = Path(__file__).resolve().parents[2] / "configs"  # the shipped config files
SCENARIO_DIR = CONFIGS_DIR / "sim"
SIM_SMOOTHER_CONFIG = CONFIGS_DIR / "smoother-sim.toml"  # the smoother's σ for simulated drives


def load_sim_config(path: Path | None = None, scenario: str | None = None) -> SimConfig:
    """Load a simulator config.

    Args:
        path: a TOML file; None loads ``configs/sim/<scenario>.toml`` when it exists, else
            the built-in defaults of that scenario.
        scenario: "circles" or "city" when no path is given.
    """
    if path is None:
        name = scenario or "circles"
        builtin = SCENARIO_DIR / f"{name}.toml"
        if builtin.exists():
            return dataclass_from_dict(SimConfig, read_toml(builtin), str(builtin))
        return dataclass_from_dict(SimConfig, {"scenario": {"kind": name}}, "<defaults>")
    return dataclass_from_dict(SimConfig, read_toml(path), str(path))


def resolve_sim_config(
    scenario: str | None = None,
    config: Path | None = None,
    duration_s: float | None = None,
    seed: int | None = None,
) -> SimConfig:
    """The scenario's config file (or ``config``) with the command-line overrides applied."""
    cfg = load_sim_config(config, scenario)
    changes: dict[str, object] = {}
    if duration_s is not None:
        changes["duration_s"] = duration_s
    if seed is not None:
        changes["seed"] = seed
    if changes:
        cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, **changes))  # type: ignore[arg-type]
    return cfg
