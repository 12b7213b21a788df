"""``gnss-ins eval RUN_FOLDER --truth truth.csv``: errors against a simulated truth."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins.errors import InputError, OutputError
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.io.trajectory import read_trajectory_csv
from gnss_ins.series import Trajectory


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror}); check the path") from None
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON ({err})") from None
    except UnicodeDecodeError as err:
        raise InputError(f"{path}: not a JSON text file (byte {err.start} is not UTF-8)") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object")
    return data


def load_truth(truth_csv: Path) -> tuple[Trajectory, dict[str, Any]]:
    """A simulated truth: ``truth.csv`` with its origin from the ``truth.json`` beside it."""
    truth_json = _read_json(truth_csv.parent / "truth.json")
    o = truth_json["origin"]
    truth, _ = read_trajectory_csv(truth_csv, (o["lat_deg"], o["lon_deg"], o["alt_m"]))
    return truth, truth_json


def run_eval(run_folder: Path, truth_csv: Path, *, overwrite: bool = False) -> str:
    """Compare ``run_folder/trajectory.csv`` with the truth; write ``eval.json``; return text."""
    summary = _read_json(run_folder / "summary.json")
    o = summary["origin"]
    est, _ = read_trajectory_csv(
        run_folder / "trajectory.csv", (o["lat_deg"], o["lon_deg"], o["alt_m"])
    )
    truth, truth_json = load_truth(truth_csv)
    outages = [(w["start_s"], w["duration_s"]) for w in summary.get("gps_outages", [])]
    ev: dict[str, Any] = trajectory_errors(est, truth, outages)
    ev["estimator"] = summary.get("estimator")
    params: dict[str, Any] = {}
    if "x_c_m" in summary:
        params["x_c_m"] = {"estimated": summary["x_c_m"], "true": truth_json["x_c_m"]}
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
    out = run_folder / "eval.json"
    if out.exists() and not overwrite:
        raise OutputError(f"{out}: exists already; pass --overwrite to replace it")
    out.write_text(json.dumps(ev, indent=2) + "\n", encoding="utf-8")
    h = ev["horizontal"]
    lines = [
        f"{ev['estimator']} vs truth: horizontal RMSE {h['rmse_m']:.3f} m "
        f"(max {h['max_m']:.2f} m), vertical RMSE {ev['vertical']['rmse_m']:.3f} m, "
        f"heading RMSE {ev['heading_rmse_deg']:.3f}°"
    ]
    for w in ev["outages"]:
        lines.append(
            f"  outage {w['start_s']:.0f}+{w['duration_s']:.0f} s: max {w['max_m']:.2f} m, "
            f"RMSE {w['rmse_m']:.2f} m"
        )
    for name, v in params.items():
        lines.append(f"  {name}: estimated {v['estimated']}, true {v['true']}")
    lines.append(f"wrote {out}")
    return "\n".join(lines)
