"""Magnetometer calibration: synthetic and simulated truth, calib.json, and every refusal."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.calib.magcal import (
    calibrate_magnetometer,
    calibration_from_dict,
    load_calibration,
    magnetic_heading_deg,
    wrap_deg,
)
from gnss_ins.config.calib import CalibConfig
from gnss_ins.errors import CalibrationError, InputError, OutputError
from gnss_ins.runs.calibrate import run_calibrate
from tests.baseline.simdata import sim_config, write_sim

H_T = 19.6e-6
HARD_T = np.array([4e-6, -6e-6, 0.0])
SOFT = np.array([[1.08, 0.05, 0.0], [0.05, 0.93, 0.0], [0.0, 0.0, 1.0]])
# Tolerances on the simulated circles (noise 0.09 µT per sample, 5000 samples): the hard
# iron within 1 % of the horizontal field and the soft iron within 1 % per entry, where the
# acceptance asked for "a few per cent".
SIM_HARD_TOL = 0.01
SIM_SOFT_TOL = 0.01


def _field(headings_deg: np.ndarray, noise_t: float = 0.0, seed: int = 0) -> np.ndarray:
    """Distorted field of a level sensor at the given magnetic headings (FLU: y left)."""
    h = np.radians(headings_deg)
    f = np.stack([H_T * np.cos(h), H_T * np.sin(h), np.full_like(h, -45e-6)], axis=1)
    rng = np.random.default_rng(seed)
    out: np.ndarray = f @ SOFT.T + HARD_T + rng.normal(0.0, noise_t, f.shape)
    return out


def test_noiseless_synthetic_calibration_is_exact() -> None:
    headings = np.linspace(0.0, 720.0, 1000, endpoint=False)
    m = _field(headings)
    m[:, 2] = -45e-6  # z untouched by the 2-D model
    cal = calibrate_magnetometer(m, CalibConfig(), rotation_deg=720.0, horizontal_t=H_T)
    assert cal.hard_iron_t[:2] == pytest.approx(HARD_T[:2], abs=1e-15)
    assert cal.soft_iron == pytest.approx(SOFT, abs=1e-9)
    assert cal.residual_rms_t < 1e-15
    heading = cal.heading_deg(m)
    assert np.max(np.abs(wrap_deg(heading - headings))) < 1e-7
    assert cal.details["heading_error_removed"]["max_deg"] > 5.0
    assert cal.details["ellipsoid"]["excited"] is False


def test_heading_convention_matches_flu() -> None:
    """The field points north: along +x the nose points north (0°); along +y (left) north
    is to the car's left, so the nose points east (90°)."""
    assert magnetic_heading_deg(np.array([[1.0, 0.0, 0.0]]))[0] == pytest.approx(0.0)
    assert magnetic_heading_deg(np.array([[0.0, 1.0, 0.0]]))[0] == pytest.approx(90.0)


@pytest.mark.parametrize(("rotation_deg", "shown"), [(200.0, "200.0"), (359.96, "359.9")])
def test_too_little_rotation_is_refused(rotation_deg: float, shown: str) -> None:
    """The message shows what it compared, never rounded up to the limit ("only 360°")."""
    m = _field(np.linspace(0.0, 200.0, 400))
    expected = (
        rf"turn through only {shown}° \(the gyro's yaw rate integrated over the IMU time "
        r"stamps, max − min\) but at least 360° is needed"
    )
    with pytest.raises(CalibrationError, match=expected):
        calibrate_magnetometer(m, CalibConfig(), rotation_deg=rotation_deg, horizontal_t=H_T)


def test_too_little_coverage_is_refused_without_a_gyro() -> None:
    m = _field(np.linspace(0.0, 200.0, 400))
    with pytest.raises(CalibrationError, match=r"only \d+ of 36 heading sectors"):
        calibrate_magnetometer(m, CalibConfig(), rotation_deg=None, horizontal_t=H_T)


def test_too_few_moving_samples_are_refused() -> None:
    m = _field(np.linspace(0.0, 720.0, 400))
    use = np.zeros(len(m), dtype=bool)
    use[:10] = True
    with pytest.raises(CalibrationError, match="only 10 magnetometer samples while moving"):
        calibrate_magnetometer(m, CalibConfig(), use=use, rotation_deg=720.0)


def test_outliers_are_left_out_and_counted() -> None:
    m = _field(np.linspace(0.0, 720.0, 1000), noise_t=5e-8)
    m[::97, :2] += 15e-6  # spikes of 15 µT
    cal = calibrate_magnetometer(m, CalibConfig(), rotation_deg=720.0, horizontal_t=H_T)
    assert cal.details["samples"]["left_out_outliers"] >= len(m[::97])
    assert np.linalg.norm(cal.hard_iron_t - HARD_T) < 0.005 * H_T


def test_without_a_position_the_soft_iron_keeps_unit_area() -> None:
    m = _field(np.linspace(0.0, 720.0, 1000))
    cal = calibrate_magnetometer(m, CalibConfig(), rotation_deg=720.0, horizontal_t=None)
    assert np.linalg.det(cal.soft_iron) == pytest.approx(1.0, rel=1e-9)
    assert cal.details["scale"].startswith("unit area")


def test_ellipsoid_method_needs_three_axes() -> None:
    m = _field(np.linspace(0.0, 720.0, 1000))
    with pytest.raises(CalibrationError, match=r"ellipsoid fit is not possible.*does not excite z"):
        calibrate_magnetometer(m, CalibConfig(method="ellipsoid"), rotation_deg=720.0)


def test_calib_json_round_trips(tmp_path: Path) -> None:
    m = _field(np.linspace(0.0, 720.0, 1000), noise_t=5e-8)
    cal = calibrate_magnetometer(m, CalibConfig(), rotation_deg=720.0, horizontal_t=H_T)
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(cal.to_dict()))
    back = load_calibration(path)
    assert back.method == cal.method
    assert back.soft_iron == pytest.approx(cal.soft_iron)
    assert back.heading_deg(m) == pytest.approx(cal.heading_deg(m))


GOOD: dict[str, Any] = {
    "format": "gnss-ins magnetometer calibration",
    "method": "ellipse",
    "hard_iron_t": [1e-6, 2e-6, 0.0],
    "soft_iron": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
    "fit_residual_rms_t": 1e-7,
    "radius_t": 2e-5,
}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"format": "something else"}, "not a gnss-ins calibration"),
        ({"hard_iron_t": None}, "'hard_iron_t' is missing|not numeric|must be 3"),
        ({"hard_iron_t": [1.0, 2.0]}, "hard_iron_t must be 3 finite numbers"),
        ({"soft_iron": [[1, 0], [0, 1]]}, "soft_iron must be a finite 3×3"),
        ({"soft_iron": [[1, 0, 0], [0, 0, 0], [0, 0, 1]]}, "soft_iron is singular"),
        ({"method": "magic"}, "method 'magic' is not one of"),
        ({"radius_t": "big"}, "not numeric"),
        ({"hard_iron_t": [1.0, 0.0, 0.0]}, r"hard_iron_t has magnitude 1 T, more than 0\.001 T"),
        ({"soft_iron": [[1e6, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"soft_iron has gains 1 to 1e\+06"),
        ({"soft_iron": [[1e-3, 0, 0], [0, 1e3, 0], [0, 0, 1]]}, r"soft_iron has gains 0\.001"),
        ({"fit_residual_rms_t": -1e-7}, r"fit_residual_rms_t = -1e-07 must be a finite RMS"),
        ({"fit_residual_rms_t": float("nan")}, r"fit_residual_rms_t = nan must be a finite"),
        ({"fit_residual_rms_t": 3e-5}, r"fit_residual_rms_t = 3e-05 .* below radius_t"),
        ({"radius_t": 0}, r"radius_t = 0\.0 must be a field strength in tesla, above 0"),
        ({"radius_t": float("nan")}, r"radius_t = nan must be a field strength"),
        ({"radius_t": 0.5}, r"radius_t = 0\.5 must be a field strength"),
    ],
    ids=[
        "format",
        "hard-none",
        "hard-short",
        "soft-shape",
        "soft-singular",
        "method",
        "radius",
        "hard-1T",
        "soft-1e6",
        "soft-1e-3",
        "residual-negative",
        "residual-nan",
        "residual-above-radius",
        "radius-0",
        "radius-nan",
        "radius-0.5T",
    ],
)
def test_bad_calib_files_are_refused(change: dict[str, Any], match: str) -> None:
    data = {**GOOD, **change}
    if change.get("hard_iron_t", 0) is None:
        del data["hard_iron_t"]
    with pytest.raises(CalibrationError, match=match):
        calibration_from_dict(data, "calib.json")


def test_unreadable_calib_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot read the calibration"):
        load_calibration(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_calibration(bad)


def test_calib_files_that_are_not_text(tmp_path: Path) -> None:
    """Non-UTF-8 bytes, or a bag given as --calib: one CalibrationError, no traceback."""
    latin = tmp_path / "latin.json"
    latin.write_bytes(b'{"format": "caf\xe9"}')
    with pytest.raises(CalibrationError, match=r"latin\.json: not a calibration file \(byte 15"):
        load_calibration(latin)
    from gnss_ins.io.sample import make_sample_recording
    from gnss_ins.io.writer import write_bag

    bag = tmp_path / "drive.bag"
    write_bag(make_sample_recording(2.0), bag)
    with pytest.raises(CalibrationError, match=r"drive\.bag: not a calibration file"):
        load_calibration(bag)


# --- simulated circles, the whole command --------------------------------------------


def test_simulated_circles_recover_hard_and_soft_iron(
    sim_circles: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    bag, truth = sim_circles
    out = tmp_path / "calib.json"
    result = run_calibrate([bag], out, plots_dir=tmp_path / "plots")
    cal = result.calibration
    hard = np.array(truth["mag"]["hard_iron_t"])
    soft = np.array(truth["mag"]["soft_iron"])
    e_enu = np.array(truth["mag"]["earth_field_enu_t"])
    horizontal = float(np.hypot(e_enu[0], e_enu[1]))
    assert np.linalg.norm(cal.hard_iron_t[:2] - hard[:2]) < SIM_HARD_TOL * horizontal
    assert cal.soft_iron[:2, :2] == pytest.approx(soft[:2, :2], abs=SIM_SOFT_TOL)
    assert cal.radius_t == pytest.approx(horizontal, rel=1e-3)  # the WMM at the drive
    assert cal.details["fit"]["corrected_axis_ratio"] == pytest.approx(1.0, abs=1e-6)
    assert cal.details["rotation_turned_deg"] > 1000
    assert cal.details["samples"]["left_out_at_rest"] > 300  # the 15 s at rest
    data = json.loads(out.read_text())
    assert data["frame"].startswith("body FLU") and data["sources"] == [str(bag)]
    assert (tmp_path / "plots" / "calibration.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    h = cal.hard_iron_t * 1e6
    sd = np.array(cal.details["sigma"]["hard_iron_t"][:2]) * 1e6
    text = result.summary()
    assert f"hard iron [{h[0]:.2f} ± {sd[0]:.2f}, {h[1]:.2f} ± {sd[1]:.2f}] µT" in text  # [4, −6]
    removed = cal.details["heading_error_removed"]["rms_deg"]
    sr = cal.details["sigma"]["heading_error_removed_rms_deg"]
    assert f"heading error removed: {removed:.1f} ± {sr:.1f}° RMS" in text
    assert json.loads(out.read_text())["sigma"]["hard_iron_t"][:2] == pytest.approx(sd / 1e6)


def test_calibrate_refuses_to_overwrite(
    sim_circles: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    out = tmp_path / "calib.json"
    out.write_text("{}")
    with pytest.raises(OutputError, match=r"exists already.*--overwrite"):
        run_calibrate([sim_circles[0]], out)
    run_calibrate([sim_circles[0]], out, overwrite=True)
    assert json.loads(out.read_text())["method"] == "ellipse"


def test_calibrate_needs_the_output_folder(
    sim_circles: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    with pytest.raises(OutputError, match="no such folder"):
        run_calibrate([sim_circles[0]], tmp_path / "nowhere" / "calib.json")


def test_a_short_circles_drive_is_refused(tmp_path: Path) -> None:
    """30 s: the car stands 10 s and then drives its lead-in and part of one circle."""
    bag, _ = write_sim(tmp_path / "short", sim_config("circles", 30.0))
    with pytest.raises(CalibrationError, match="turn through only"):
        run_calibrate([bag], tmp_path / "calib.json")
    assert not (tmp_path / "calib.json").exists()


def test_min_max_method_is_worse_on_a_rotated_soft_iron(
    sim_circles: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    cfg = tmp_path / "b.toml"
    cfg.write_text('[calib]\nmethod = "min-max"\n')
    mm = run_calibrate([sim_circles[0]], tmp_path / "mm.json", config=cfg).calibration
    direct = run_calibrate([sim_circles[0]], tmp_path / "e.json").calibration
    assert mm.method == "min-max"
    assert mm.residual_rms_t > 3 * direct.residual_rms_t
    cmp = direct.details["comparison"]["min-max"]["heading_difference_to_chosen"]
    assert cmp["rms_deg"] > 0.5


def test_unknown_config_key_is_refused(
    sim_circles: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    from gnss_ins.errors import ConfigError

    cfg = tmp_path / "b.toml"
    cfg.write_text("[calib]\nbogus = 1\n")
    with pytest.raises(ConfigError, match=r"unknown key calib\.bogus"):
        run_calibrate([sim_circles[0]], tmp_path / "c.json", config=cfg)


# --- the real circles ------------------------------------------------------------------


@pytest.mark.real
def test_real_circles_calibrate_round(real_dir: Path, tmp_path: Path) -> None:
    d = real_dir / "freecode23-2024-03-24" / "circles"
    result = run_calibrate(
        [d / "circle_imu.bag", d / "circle_gps.bag"], tmp_path / "calib.json", plots_dir=tmp_path
    )
    cal = result.calibration
    fit = cal.details["fit"]
    assert 0.8 < fit["axis_ratio"] < 0.92  # the car distorts the circle by ~14 %
    assert fit["corrected_axis_ratio"] == pytest.approx(1.0, abs=1e-3)
    assert cal.residual_rms_t / cal.radius_t < 0.06
    assert cal.details["rotation_turned_deg"] > 1500  # about five circles
    assert 15e-6 < np.linalg.norm(cal.hard_iron_t) < 17e-6


def test_calib_config_fields_are_documented() -> None:
    """Every [calib] key is in configs/baseline.toml (the file test keeps the values)."""
    text = (Path(__file__).resolve().parents[2] / "configs" / "baseline.toml").read_text()
    for f in dataclasses.fields(CalibConfig):
        assert f"\n{f.name} = " in text


def test_calibration_sigma_matches_the_errors_on_simulated_circles(tmp_path: Path) -> None:
    """calibrate's σ of the hard iron, the soft iron and the heading error removed, against
    the simulator's truth on 8 circles drives of 150 s (its slow field disturbance on):
    error/σ is about 1. Measured over 12 seeds: RMS 1.22 over the five parameters (hard iron
    1.81 / 1.49, soft iron 0.72 / 1.02 / 0.67), 68 % of |error/σ| below 1."""
    from gnss_ins.calib.drive import calibrate_recording
    from gnss_ins.config.calib import CalibConfig
    from gnss_ins.config.common import Config
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.io.load import load_recording
    from gnss_ins.sim.simulate import simulate, write_simulation

    z, removed = [], []
    for seed in range(1, 9):
        r = simulate(resolve_sim_config("circles", duration_s=150.0, seed=seed))
        write_simulation(r, tmp_path / str(seed))
        rec = load_recording([tmp_path / str(seed) / "drive.bag"])
        cal = calibrate_recording(rec, CalibConfig(), Config().stationary, ["sim"])
        sg = cal.details["sigma"]
        assert sg["parts"] >= 3 and "batch means" in sg["method"]
        hi = np.array(r.params["mag"]["hard_iron_t"][:2])
        A = np.array(r.params["mag"]["soft_iron"])[:2, :2]
        est = [*cal.hard_iron_t[:2], cal.soft_iron[0, 0], cal.soft_iron[0, 1], cal.soft_iron[1, 1]]
        truth = [*hi, A[0, 0], A[0, 1], A[1, 1]]
        sd = [*sg["hard_iron_t"][:2], *np.array(sg["soft_iron"]).ravel()[[0, 1, 3]]]
        z.append((np.array(est) - truth) / np.array(sd))
        # The heading error removed: the truth's calibration on the same samples.
        m = rec.mag.field_t  # type: ignore[union-attr]
        raw = magnetic_heading_deg(m)
        c_true = np.linalg.solve(A, (m[:, :2] - hi).T).T
        true_removed = np.sqrt(np.mean(wrap_deg(raw - magnetic_heading_deg(c_true)) ** 2))
        removed.append(
            (cal.details["heading_error_removed"]["rms_deg"] - true_removed)
            / sg["heading_error_removed_rms_deg"]
        )
    zs = np.array(z)
    rms = np.sqrt(np.mean(zs**2, axis=0))
    assert 0.7 < float(np.sqrt(np.mean(zs**2))) < 1.6  # measured 1.22 (12 seeds)
    assert np.all(rms[2:] < 1.4)  # soft iron: measured 0.67-1.02
    assert np.all(rms[:2] < 2.5)  # hard iron: measured 1.49-1.81 (a short drive's few parts)
    assert 0.5 < float(np.mean(np.abs(zs) < 1.0)) < 0.85  # 68 % for an honest σ
    assert float(np.sqrt(np.mean(np.square(removed)))) < 2.5
