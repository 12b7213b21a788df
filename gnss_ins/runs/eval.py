"""``gnss-ins eval RUN_FOLDER --truth truth.csv``: errors against a simulated truth.

The run's ``reading`` (what the reader counted of the drive, from its ``summary.json``:
:func:`gnss_ins.recording.reading_summary`) is carried into ``eval.json`` and printed as
``smooth`` prints it: the errors are those of the data the reader kept.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins.eval.metrics import check_overlap, same_drive_warnings, trajectory_errors
from gnss_ins.io.jsonfile import read_json_object, write_json
from gnss_ins.io.output import StagedFiles, check_file_target
from gnss_ins.io.trajectory import load_truth, read_trajectory_csv
from gnss_ins.recording import reading_lines, reading_warnings


def _vec(v: Any, scale: float, decimals: int) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_vec(x, scale, decimals) for x in v) + "]"
    return "n/a" if v is None else f"{scale * float(v):.{decimals}f}"


def parameter_lines(params: dict[str, Any]) -> list[str]:
    """The estimated calibration against the truth, rounded, with units."""
    out = []
    if "x_c_m" in params:
        v = params["x_c_m"]
        err = (v["estimated"] - v["true"]) * 1e3 if v["estimated"] is not None else None
        out.append(
            f"  x_c: estimated {_vec(v['estimated'], 1.0, 3)} m, true {_vec(v['true'], 1.0, 3)} m"
            + (f" (error {err:+.0f} mm)" if err is not None else "")
        )
    if "rear_slip_s" in params:
        v = params["rear_slip_s"]
        out.append(
            f"  rear-axle slip: estimated {_vec(v['estimated'], 1.0, 3)} s, true "
            f"{_vec(v['true'], 1.0, 3)} s"
        )
    if "gnss_antenna_lever_arm_m" in params:
        v = params["gnss_antenna_lever_arm_m"]
        out.append(
            f"  antenna lever arm (forward, left, up): estimated {_vec(v['estimated'], 1.0, 2)} "
            f"m, true {_vec(v['true'], 1.0, 2)} m"
        )
    if "hard_iron_t" in params:
        v = params["hard_iron_t"]
        out.append(
            f"  hard iron: estimated {_vec(v['estimated'][:2], 1e6, 2)} µT, true "
            f"{_vec(v['true'][:2], 1e6, 2)} µT (error {v['error_fraction_of_field']:.1%} of |B|)"
        )
    return out


def run_eval(run_folder: Path, truth_csv: Path, *, overwrite: bool = False) -> str:
    """Compare ``run_folder/trajectory.csv`` with the truth; write ``eval.json``; return text."""
    summary = read_json_object(run_folder / "summary.json")
    o = summary["origin"]
    est, _ = read_trajectory_csv(
        run_folder / "trajectory.csv", (o["lat_deg"], o["lon_deg"], o["alt_m"])
    )
    truth, truth_json = load_truth(truth_csv)
    out = run_folder / "eval.json"
    check_file_target(out, overwrite=overwrite)
    overlap = check_overlap(est, truth, str(run_folder / "trajectory.csv"), str(truth_csv))
    outages = [(w["start_s"], w["duration_s"]) for w in summary.get("gps_outages", [])]
    ev: dict[str, Any] = trajectory_errors(est, truth, outages)
    ev["warnings"] = same_drive_warnings(ev, overlap)
    ev["estimator"] = summary.get("estimator")
    params: dict[str, Any] = {}
    if "x_c_m" in summary:
        params["x_c_m"] = {"estimated": summary["x_c_m"], "true": truth_json["x_c_m"]}
    if "rear_slip_s" in summary:  # drives simulated before the slip existed had none
        true_k = truth_json.get("rear_slip_s", 0.0)
        params["rear_slip_s"] = {"estimated": summary["rear_slip_s"], "true": true_k}
    if "gnss_antenna_lever_arm_m" in summary:
        params["gnss_antenna_lever_arm_m"] = {
            "estimated": summary["gnss_antenna_lever_arm_m"],
            "true": truth_json["body_p_antenna_m"],
        }
    if "mag_calibration" in summary:
        est_b = np.array(summary["mag_calibration"]["hard_iron_t"])
        true_b = np.array(truth_json["mag"]["hard_iron_t"])
        field = float(np.linalg.norm(truth_json["mag"]["earth_field_enu_t"]))
        params["hard_iron_t"] = {
            "estimated": est_b.tolist(),
            "true": true_b.tolist(),
            "error_fraction_of_field": float(np.linalg.norm((est_b - true_b)[:2]) / field),
        }
    ev["parameters"] = params
    reading = summary.get("reading", {})
    ev["reading"] = reading
    with StagedFiles([out], overwrite=overwrite) as staged, staged.writing() as tmp:
        write_json(tmp[0], ev)
    h = ev["horizontal"]
    lines = [
        f"{ev['estimator']} vs truth: horizontal RMSE {h['rmse_m']:.3f} m "
        f"(max {h['max_m']:.2f} m), vertical RMSE {ev['vertical']['rmse_m']:.3f} m, "
        f"heading RMSE {ev['heading_rmse_deg']:.3f}°"
    ]
    lines += reading_lines(reading)
    for w in ev["outages"]:
        lines.append(
            f"  outage {w['start_s']:g} s + {w['duration_s']:g} s: max {w['max_m']:.2f} m, "
            f"RMSE {w['rmse_m']:.2f} m"
        )
    lines += parameter_lines(params)
    lines += [f"warning: {w}" for w in reading_warnings(reading) + ev["warnings"]]
    lines.append(f"wrote {out}")
    return "\n".join(lines)
