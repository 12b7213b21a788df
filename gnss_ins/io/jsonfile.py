"""The one JSON writer of every output (``summary.json``, ``comparison.json``, ``eval.json``,
``calib.json``): strict JSON that any parser reads.

Python's ``json`` writes ``NaN`` and ``Infinity`` by default, which are not JSON (RFC 8259)
and which ``jq``, JavaScript and many other readers refuse. Here numpy values become plain
Python values, every non-finite float becomes ``null``, and ``allow_nan=False`` makes a
missed case an error instead of a silently invalid file. :func:`read_json_object` reads one
back (a run's ``summary.json``, a truth's ``truth.json``), every failure one InputError.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins.errors import InputError


def jsonable(value: Any) -> Any:
    """Plain JSON data: numpy scalars and arrays to Python, NaN and infinities to None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def json_text(data: Any) -> str:
    """``data`` as strict, indented JSON text with a final newline."""
    return json.dumps(jsonable(data), indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def write_json(path: Path, data: Any) -> Path:
    """Write ``data`` to ``path`` as strict JSON (see the module docstring)."""
    path.write_text(json_text(data), encoding="utf-8")
    return path


# The names both estimators' summary.json use for the same things (the smoother's and the
# baseline's summaries may hold more, each under its own name).
SUMMARY_KEYS = (
    "estimator",  # "smoother" or "baseline"
    "version",  # gnss-ins version that wrote it
    "inputs",  # {"drive": [...], "calibration": {...}, "gps_outages": ["START:DURATION", ...]}
    "origin",  # {"lat_deg", "lon_deg", "alt_m"} of the local ENU frame
    "x_c_m",  # the IMU's offset ahead of the centre of rotation
    "x_c_sigma_m",  # its 1σ
    "gnss_latency_s",
    "imu_mounting_yaw_deg",
    "imu_mounting_yaw_sigma_deg",
    "declination_deg",
    "mag_calibration",
    "gps_outages",  # [{"start_s", "duration_s", ...}]
    "warnings",  # plain-language warnings, [] when none
    "config",
)


def write_summary(path: Path, summary: dict[str, Any]) -> Path:
    """Write an estimator's ``summary.json`` (strict JSON, every name of :data:`SUMMARY_KEYS`)."""
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:  # a programming error, not bad input
        raise ValueError(f"summary for {path} lacks {', '.join(missing)}")
    return write_json(path, summary)


def read_json_object(path: Path) -> dict[str, Any]:
    """A JSON file holding one object; unreadable, invalid or other JSON is an InputError."""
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
