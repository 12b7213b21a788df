"""The trajectory CSV contract shared by the simulator's truth, the baseline and the smoother.

``trajectory.csv`` starts with exactly :data:`TRAJECTORY_COLUMNS` (position of the IMU; ENU
relative to the origin given beside it; heading clockwise from true north in [0, 360));
estimators may append columns (e.g. ``sigma_east_m``).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import CsvError, OutputError
from gnss_ins.series import Trajectory

TRAJECTORY_COLUMNS = (
    "stamp_ns",
    "east_m",
    "north_m",
    "up_m",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "vel_east_mps",
    "vel_north_mps",
    "vel_up_mps",
    "heading_deg",
    "pitch_deg",
    "roll_deg",
)


def write_trajectory_csv(
    traj: Trajectory,
    path: Path,
    extra: dict[str, NDArray[np.float64]] | None = None,
    *,
    overwrite: bool = False,
) -> None:
    """Write ``traj`` (and extra columns of the same length) as a trajectory CSV."""
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: exists already; remove it or choose another output")
    extra = extra or {}
    for name, col in extra.items():
        if len(col) != len(traj):
            raise ValueError(f"extra column {name} has {len(col)} rows, expected {len(traj)}")
    cols = [
        traj.enu_m[:, 0],
        traj.enu_m[:, 1],
        traj.enu_m[:, 2],
        traj.lat_deg,
        traj.lon_deg,
        traj.alt_m,
        traj.vel_enu_mps[:, 0],
        traj.vel_enu_mps[:, 1],
        traj.vel_enu_mps[:, 2],
        np.mod(traj.heading_deg, 360.0),
        traj.pitch_deg,
        traj.roll_deg,
        *extra.values(),
    ]
    fmts = ["%.4f"] * 3 + ["%.9f", "%.9f", "%.4f"] + ["%.4f"] * 3 + ["%.4f"] * 3
    fmts += ["%.6g"] * len(extra)
    row_format = "%d," + ",".join(fmts) + "\n"  # one % per row: 40x faster than per value
    body = np.column_stack(cols).tolist()
    text = "".join(
        row_format % (stamp, *row) for stamp, row in zip(traj.stamp_ns.tolist(), body, strict=True)
    )
    with path.open("w", newline="", encoding="utf-8") as f:
        f.write(",".join([*TRAJECTORY_COLUMNS, *extra]) + "\n")
        f.write(text)


def read_trajectory_csv(
    path: Path, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> tuple[Trajectory, dict[str, NDArray[np.float64]]]:
    """Read a trajectory CSV back: the trajectory and any extra columns by name."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise CsvError(f"{path}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise CsvError(
            f"{path}: not a trajectory CSV (byte {err.start} is not UTF-8); give the truth.csv "
            "or trajectory.csv a run or the simulator wrote"
        ) from None
    lines = text.splitlines()
    header = _checked_header(path, lines[0].split(",") if lines else None)
    stamps, data = _parse_fast(lines[1:], len(header))
    if stamps is None or data is None:  # something unusual: the row-by-row parse says what
        stamps, data = _parse_rows(path, text, header)
    traj = Trajectory(
        stamps,
        data[:, 0:3],
        data[:, 3],
        data[:, 4],
        data[:, 5],
        data[:, 6:9],
        data[:, 9],
        data[:, 10],
        data[:, 11],
        origin,
    )
    extra = {name: data[:, 12 + i] for i, name in enumerate(header[len(TRAJECTORY_COLUMNS) :])}
    return traj, extra


def _checked_header(path: Path, header: list[str] | None) -> list[str]:
    if header is None or tuple(header[: len(TRAJECTORY_COLUMNS)]) != TRAJECTORY_COLUMNS:
        raise CsvError(
            f"{path}: not a trajectory CSV: the header must start with "
            f"{','.join(TRAJECTORY_COLUMNS)}; got {','.join(header or [])[:200]}"
        )
    return header


def _parse_fast(
    rows: list[str], n_cols: int
) -> tuple[NDArray[np.int64] | None, NDArray[np.float64] | None]:
    """The rows as the files we write them (plain numbers, no quotes, no blank lines), parsed
    in C; (None, None) for anything else."""
    if not rows:
        return None, None
    try:
        stamps = np.loadtxt(rows, delimiter=",", comments=None, dtype=np.int64, usecols=0, ndmin=1)
        data = np.loadtxt(
            rows, delimiter=",", comments=None, dtype=np.float64, usecols=range(1, n_cols), ndmin=2
        )
    except (ValueError, OverflowError):
        return None, None
    if len(stamps) != len(rows) or data.shape != (len(rows), n_cols - 1):
        return None, None
    return stamps, data


def _parse_rows(
    path: Path, text: str, header: list[str]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Row by row, with a message naming the first row that does not parse."""
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        next(reader, None)
        rows = list(reader)
    except csv.Error as err:
        raise CsvError(
            f"{path}: not a trajectory CSV ({err}); give the truth.csv or trajectory.csv "
            "a run or the simulator wrote"
        ) from None
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise CsvError(
                f"{path}: row {i + 2} has {len(r)} fields, the header {len(header)}; the file "
                "is damaged or cut: write it again"
            )
    try:
        stamps = np.array([int(r[0]) for r in rows], dtype=np.int64)
        data = np.array([[float(x) for x in r[1:]] for r in rows], dtype=np.float64)
    except (ValueError, IndexError, OverflowError) as err:
        raise CsvError(f"{path}: a row does not parse ({err})") from None
    return stamps, data.reshape(len(rows), len(header) - 1)
