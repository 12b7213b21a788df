"""The baseline's building blocks against synthetic signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from gnss_ins.baseline.deadreckon import (
    align_first_straight,
    dead_reckon,
    fuse_with_gps,
    gate_fixes,
    straight_runs,
    within_time_s,
)
from gnss_ins.baseline.dynamics import agreement, fit_x_c, to_car_frame
from gnss_ins.baseline.filters import highpass, lowpass, lowpass_gain
from gnss_ins.baseline.gps import course_deg, estimate_latency_s, parse_outage
from gnss_ins.baseline.velocity import (
    corrected_velocity,
    held_bias,
    quiet_runs,
    robust_bias,
    runs,
    trim_runs,
)
from gnss_ins.baseline.yaw import complementary_heading_deg, gyro_heading_deg, wrap180
from gnss_ins.errors import InputError

FS = 40.0
T = np.arange(0.0, 600.0, 1.0 / FS)


def test_lowpass_plus_highpass_is_the_signal() -> None:
    x = np.random.default_rng(0).normal(size=4000).cumsum()
    assert lowpass(x, FS, 0.01) + highpass(x, FS, 0.01) == pytest.approx(x, abs=1e-9)
    f = np.array([1e-4, 0.01, 1.0])
    g = lowpass_gain(f, FS, 0.01)
    assert g[0] == pytest.approx(1.0, abs=1e-3) and g[1] == pytest.approx(0.5, abs=1e-3)
    assert g[2] < 1e-3


def test_gyro_heading_turns_clockwise_for_a_negative_rate() -> None:
    """+gyro z (FLU) turns left, so heading (clockwise from north) falls."""
    h = gyro_heading_deg(T[:401], np.full(401, np.radians(9.0)), 90.0)
    assert h[-1] == pytest.approx(90.0 - 90.0, abs=1e-9)  # 10 s at 9°/s left


def test_complementary_takes_the_gyro_shape_and_the_magnetometer_level() -> None:
    """Truth turns through north many times. The gyro heading drifts linearly; the
    magnetometer is noisy and wrapped. The blend follows the truth better than either."""
    truth = 200.0 * np.sin(2 * np.pi * T / 120.0) + 0.5 * T  # crosses 0/360 repeatedly
    rng = np.random.default_rng(1)
    mag = np.mod(truth + rng.normal(0.0, 8.0, T.size), 360.0)
    gyro = truth + 0.05 * T + 30.0  # 0.05 °/s drift and a wrong start
    comp = complementary_heading_deg(mag, gyro, FS, 0.005, 0.005)
    err = lambda h: float(np.sqrt(np.mean(wrap180(h - truth)[400:-400] ** 2)))  # noqa: E731
    assert err(comp) < 0.3 * err(mag) and err(comp) < 0.1 * err(gyro)
    # Unwrapping is done on the slow difference: no slip by a turn anywhere.
    assert np.max(np.abs(comp - truth)) < 30.0


def test_unequal_cutoffs_follow_the_definition() -> None:
    """LP_m(mag) + (1 − LP_g)(gyro): no longer complementary (equal inputs do not pass
    through unchanged), which is why the config's cut-offs default to equal."""
    mag = 30.0 * np.sin(2 * np.pi * T / 60.0)
    gyro = mag + 0.01 * T
    comp = complementary_heading_deg(mag, gyro, FS, 0.01, 0.02)
    d = np.radians(mag - gyro)  # the difference low-passed as an angle (its unit vector)
    lp = lowpass(np.column_stack([np.cos(d), np.sin(d)]), FS, 0.01)
    circular = np.degrees(np.arctan2(lp[:, 1], lp[:, 0]))
    expected = gyro + circular + lowpass(gyro, FS, 0.01) - lowpass(gyro, FS, 0.02)
    assert comp == pytest.approx(expected, abs=1e-6)
    # ... which is LP_m(mag) + (1 − LP_g)(gyro) where the difference stays small
    linear = lowpass(mag, FS, 0.01) + gyro - lowpass(gyro, FS, 0.02)
    assert np.max(np.abs(comp - linear)) < 0.2


def test_a_magnetometer_turning_once_around_does_not_slip_the_heading() -> None:
    """drive1 without --calib at 283 s: standing, the magnetometer heading swings once
    around in 12 s while the gyro is still. Unwrapping the difference kept the 360° and the
    filter slid the heading a whole turn over the next minutes (62° RMS on drive1); as an
    angle the excursion weighs what it lasts."""
    n = T.size
    truth = np.full(n, 40.0)
    rng = np.random.default_rng(3)
    mag = truth + rng.normal(0.0, 3.0, n)
    swing = (T >= 200.0) & (T < 212.0)
    mag[swing] += 360.0 * (T[swing] - 200.0) / 12.0  # once around, back where it was
    mag = np.mod(mag, 360.0)
    gyro = truth + 10.0  # still; starts 10° off
    comp = complementary_heading_deg(mag, gyro, FS, 0.002, 0.002)
    err = np.abs(comp - truth)
    assert err.max() < 0.5  # 0.12°: the 12 s swing averages out, the 10° start is pulled in
    # (before: 357.5°, the turn kept)


def _rest_runs(rest_s: list[tuple[float, float]]) -> list[tuple[int, int]]:
    mask = np.zeros(T.size, dtype=bool)
    for a, b in rest_s:
        mask |= (a <= T) & (b > T)
    return runs(mask)


def test_corrected_velocity_removes_a_constant_bias_error_exactly() -> None:
    """Between two stops a constant bias error is a linear drift: the update removes it."""
    v_true = np.where((T > 20) & (T < 80), 10.0 * np.sin(np.pi * (T - 20) / 60.0) ** 2, 0.0)
    accel = np.gradient(v_true, T) + 0.05  # a 0.05 m/s² bias error while moving
    rest = _rest_runs([(0, 20), (80, 100)])
    v = corrected_velocity(T, accel, rest)
    assert np.max(np.abs(v - v_true)[T < 100]) < 0.02
    assert np.all(v >= 0.0)


def test_biases_held_and_robust() -> None:
    x = np.zeros(T.size)
    rest = _rest_runs([(0, 20), (100, 110), (200, 230), (300, 303), (400, 410), (500, 510)])
    for (s, e), value in zip(rest, [0.1, -0.5, 0.11, 5.0, 0.12, 0.09], strict=True):
        x[s:e] = value
    held = held_bias(x, rest)
    assert held[rest[1][0] + 5] == pytest.approx(-0.5)
    assert held[rest[1][1] + 5] == pytest.approx(-0.5)  # held until the next stop
    rb = robust_bias(x, rest, floor=0.05)
    assert rb.rejected == (1, 3)  # the creeping car and the steep camber
    expected = (0.1 * 20 + 0.11 * 30 + 0.12 * 10 + 0.09 * 10) / 70
    assert rb.bias == pytest.approx(expected, rel=1e-3)


def test_rest_intervals_are_trimmed_to_their_quiet_part() -> None:
    rest = _rest_runs([(0, 20)])
    trimmed = trim_runs(T, rest, 1.0)
    assert T[trimmed[0][0]] == pytest.approx(1.0) and T[trimmed[0][1] - 1] == pytest.approx(
        19.0, abs=0.03
    )
    accel = np.zeros((T.size, 2))
    accel[(T > 15) & (T < 20), 0] = 0.5  # a gentle start 5 s before the test says so
    quiet = quiet_runs(T, accel, trimmed, 0.1, 1.0)
    assert T[quiet[0][1] - 1] <= 15.0


def test_mount_yaw_and_x_c_are_fitted_together() -> None:
    """An IMU turned 7° clockwise of the car's axis: the forward acceleration leaks into
    its lateral axis; turning the frame by the fitted correction converges on −7°."""
    rng = np.random.default_rng(2)
    omega = lowpass(rng.normal(0.0, 0.3, T.size), FS, 0.1, 2) * 3
    omega_dot = np.gradient(omega, T)
    v = 8.0 + 20.0 * lowpass(rng.normal(0.0, 1.0, T.size), FS, 0.05, 2)
    fwd = np.gradient(v, T) - omega**2 * 0.3
    left = omega * v + omega_dot * 0.3
    imu = to_car_frame(np.stack([fwd, left], axis=1), 7.0)  # car → IMU: the inverse turn
    mount, use = 0.0, np.ones(T.size, dtype=bool)
    for _ in range(3):
        car = to_car_frame(imu, mount)
        fit = fit_x_c(car[:, 1] - omega * v, omega_dot, use, 100, car[:, 0])
        mount += float(np.degrees(fit.mount_rad))
    assert mount == pytest.approx(-7.0, abs=1e-6)
    assert fit.x_c_m == pytest.approx(0.3, abs=1e-6)
    back = to_car_frame(imu, mount)
    assert back[:, 0] == pytest.approx(fwd, abs=1e-6) and back[:, 1] == pytest.approx(
        left, abs=1e-6
    )


def test_x_c_noiseless_is_exact_and_hac_error_exceeds_the_naive_one() -> None:
    omega = 0.4 * np.sin(2 * np.pi * T / 30.0) ** 3
    omega_dot = np.gradient(omega, T)
    v = 8.0 + 2.0 * np.sin(T / 17.0)
    y = omega * v + 0.3 * omega_dot + 0.02
    use = np.ones(T.size, dtype=bool)
    fit = fit_x_c(y - omega * v, omega_dot, use, 400)
    assert fit.x_c_m == pytest.approx(0.3, abs=1e-9) and fit.intercept_mps2 == pytest.approx(0.02)
    noise = lowpass(np.random.default_rng(3).normal(0.0, 0.3, T.size), FS, 0.5, 2)
    noisy = fit_x_c(y - omega * v + noise, omega_dot, use, 400)
    assert noisy.se_m > 3 * noisy.se_naive_m  # correlated residuals: the naive error lies
    assert abs(noisy.x_c_m - 0.3) < 4 * noisy.se_m
    a = agreement(omega * v, y, use)
    assert a.correlation > 0.99 and a.slope == pytest.approx(1.0, abs=0.05)


def test_latency_is_found_from_speed_changes() -> None:
    v = np.clip(8.0 * np.sin(2 * np.pi * T / 50.0), 0.0, None) + 0.2 * np.sin(T)
    accel = np.gradient(v, T)
    t_fix = np.arange(0.0, 600.0, 1.0)
    speed_t = t_fix + 0.4  # stamped 0.4 s late
    lag, corr = estimate_latency_s(T, accel, speed_t, np.interp(t_fix, T, v), 2.5)
    assert lag == pytest.approx(0.4, abs=0.03) and corr > 0.95


def test_outage_strings() -> None:
    o = parse_outage("120:30.5")
    assert (o.start_s, o.duration_s) == (120.0, 30.5)
    for bad in ("120", "a:b", "10:0", "-5:10", "1:2:3"):
        with pytest.raises(InputError, match="--gps-outage"):
            parse_outage(bad)


def test_course_and_dead_reckoning_on_a_square() -> None:
    """10 m/s east for 50 s, then north: course 90° then 0°; DR reproduces the corner."""
    heading = np.where(T < 50.0, 90.0, 0.0)
    speed = np.full(T.size, 10.0)
    dr = dead_reckon(T, speed, heading, np.zeros(2))
    assert dr[np.searchsorted(T, 50.0)] == pytest.approx([500.0, 0.0], abs=0.3)
    tf = np.arange(0.0, 100.0, 1.0)
    fix = np.stack([np.interp(tf, T, dr[:, 0]), np.interp(tf, T, dr[:, 1])], axis=1)
    ct, cd = course_deg(tf, fix, 3.0, 2.5)
    assert cd[ct < 49] == pytest.approx(90.0) and cd[ct > 51] == pytest.approx(0.0, abs=1e-9)


def test_alignment_finds_a_heading_offset_and_scale() -> None:
    speed = np.where(T > 10, 10.0, 0.0)
    truth = dead_reckon(T, speed, np.full(T.size, 45.0), np.zeros(2))
    biased = dead_reckon(T, 0.9 * speed, np.full(T.size, 40.0), np.zeros(2))
    tf = np.arange(0.0, 600.0, 1.0)
    fix = np.stack([np.interp(tf, T, truth[:, 0]), np.interp(tf, T, truth[:, 1])], axis=1)
    segs = straight_runs(T, speed, np.zeros(T.size), 3.0, 3.0, 6.0)
    al = align_first_straight(T, biased, segs, tf, fix)
    assert al.found and al.rotation_deg == pytest.approx(5.0, abs=1e-6)
    assert al.scale == pytest.approx(1 / 0.9, rel=1e-6)
    none = align_first_straight(T, biased, [], tf, fix)
    assert not none.found and "no straight stretch" in none.note


def test_gate_leaves_out_jumps_and_fusion_hangs_from_the_last_fix() -> None:
    speed = np.full(T.size, 5.0)
    dr = dead_reckon(T, speed, np.full(T.size, 0.0), np.zeros(2))
    tf = np.arange(1.0, 100.0, 1.0)
    fix = np.stack([np.zeros(tf.size), 5.0 * tf], axis=1)
    fix[10] += [30.0, 0.0]  # an outlier
    fix[:3] += [40.0, -50.0]  # the receiver's first fixes
    gate = gate_fixes(T, dr, tf, fix, 0.0, np.zeros(2), 10.0, 1.0)
    ok = gate.accepted
    assert gate.reacquired_at_s == ()
    assert not ok[:3].any() and not ok[10] and ok[3:10].all() and ok[11:].all()
    fused = fuse_with_gps(T, dr, tf[ok], fix[ok], 0.0, np.zeros(2))
    assert np.max(np.abs(fused.en_m[T < 100] - dr[T < 100])) < 1e-9
    err = np.full(99, 1.0)
    assert within_time_s(T[::40][:99], err, 2.0, 600.0) == 600.0
    err[50] = 2.5
    assert within_time_s(T[::40][:99], err, 2.0, 600.0) == pytest.approx(50.0)
