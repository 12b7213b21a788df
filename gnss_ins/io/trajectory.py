"""The trajectory CSV contract shared by the simulator's truth, the baseline and the smoother.

``trajectory.csv`` starts with exactly :data:`TRAJECTORY_COLUMNS` (position of the IMU; ENU
relative to the origin given beside it; heading clockwise from true north in [0, 360));
estimators may append columns (e.g. ``sigma_east_m``). Both estimators write their rows on
one grid, :func:`output_grid` (so evo associates them pose for pose). A simulated truth is
``truth.csv`` with its origin in the ``truth.json`` beside it (:func:`load_truth`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import CsvError, OutputError
from gnss_ins.fixes import Outage, usable_fixes
from gnss_ins.io.fixedtext import format_rows
from gnss_ins.io.jsonfile import read_json_object
from gnss_ins.series import GnssSeries, Trajectory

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


def output_grid(stamp_ns: NDArray[np.int64], rate_hz: float) -> NDArray[np.int64]:
    """The stamps of trajectory.csv: the first IMU stamp + k / ``rate_hz`` up to the last IMU
    stamp, which ends the grid (ns since the epoch). One grid for both estimators."""
    first, last = int(stamp_ns[0]), int(stamp_ns[-1])
    step = NS_PER_S / rate_hz
    n = int(np.floor((last - first) / step))
    grid = first + np.round(np.arange(n + 1) * step).astype(np.int64)
    if grid[-1] < last:
        grid = np.append(grid, np.int64(last))
    return grid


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
    fixed = "%d," + ",".join(["%.4f"] * 3 + ["%.9f", "%.9f", "%.4f"] + ["%.4f"] * 6) + "\n"
    text = format_rows(fixed, [traj.stamp_ns, *cols[:12]])
    if extra:  # the σ columns in %.6g (a general format: per value), appended to each row
        shown = [[f"{v:.6g}" for v in c.tolist()] for c in cols[12:]]
        rows = text.split("\n")[:-1]
        text = "".join(f"{','.join(r)}\n" for r in zip(rows, *shown, strict=True))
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


FIX_COLUMNS = ("stamp_ns", "valid_ns", "lat_deg", "lon_deg", "alt_m", "fix_quality", "status")
"""``gnss_fixes.csv`` of a run folder: each GNSS fix (the antenna) with its receive stamp,
its time of validity as the estimator estimated it (receive stamp − latency), and what the
estimator did with it (:data:`FIX_STATUS`)."""

FIX_STATUS = ("used", "withheld", "rejected", "unusable")
"""used; withheld by a ``--gps-outage``; left out as a gross error; unusable (no position or
a fix quality below the minimum: :func:`gnss_ins.fixes.usable_fixes`)."""


@dataclass(frozen=True)
class FixTable:
    """The rows of ``gnss_fixes.csv`` (:data:`FIX_COLUMNS`)."""

    stamp_ns: NDArray[np.int64]
    valid_ns: NDArray[np.int64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    alt_m: NDArray[np.float64]
    fix_quality: NDArray[np.int64]
    status: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def where(self, *status: str) -> NDArray[np.bool_]:
        """(N,) True for the rows of any of these statuses."""
        return np.isin(np.array(self.status, dtype=object), status)


def fix_table(
    gnss: GnssSeries,
    latency_s: float,
    min_fix_quality: int,
    outages: Sequence[Outage],
    first_message_ns: int,
    rejected_ns: Sequence[int] = (),
) -> FixTable:
    """The fixes of a run: usable by :func:`gnss_ins.fixes.usable_fixes` at
    ``min_fix_quality``, withheld by the ``outages`` (s from ``first_message_ns``),
    ``rejected_ns`` the receive stamps of those left out as gross errors; the time of
    validity is the receive stamp − ``latency_s`` (a non-finite latency counts 0)."""
    usable = usable_fixes(gnss, min_fix_quality)
    t_s = (gnss.stamp_ns - first_message_ns).astype(np.float64) / NS_PER_S
    withheld = np.zeros(len(gnss.stamp_ns), dtype=bool)
    for o in outages:
        withheld |= o.covers(t_s)
    lag_ns = round(latency_s * NS_PER_S) if np.isfinite(latency_s) else 0
    rejected = np.isin(gnss.stamp_ns, np.asarray(rejected_ns, dtype=np.int64))
    status = np.where(
        ~usable, "unusable", np.where(withheld, "withheld", np.where(rejected, "rejected", "used"))
    )
    return FixTable(
        gnss.stamp_ns,
        gnss.stamp_ns - lag_ns,
        gnss.lat_deg,
        gnss.lon_deg,
        gnss.alt_m,
        gnss.fix_quality,
        tuple(str(s) for s in status),
    )


def write_fixes_csv(table: FixTable, path: Path) -> Path:
    """Write ``gnss_fixes.csv`` (:data:`FIX_COLUMNS`); refuses an existing file."""
    if path.exists():
        raise OutputError(f"{path}: exists already; remove it or choose another output")
    with path.open("w", newline="", encoding="utf-8") as f:
        f.write(",".join(FIX_COLUMNS) + "\n")
        for k in range(len(table)):
            f.write(
                f"{table.stamp_ns[k]},{table.valid_ns[k]},{table.lat_deg[k]:.9f},"
                f"{table.lon_deg[k]:.9f},{table.alt_m[k]:.4f},{table.fix_quality[k]},"
                f"{table.status[k]}\n"
            )
    return path


def read_fixes_csv(path: Path) -> FixTable:
    """Read ``gnss_fixes.csv`` back.

    Raises:
        CsvError: unreadable, another header, a row that does not parse or an unknown status.
    """
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(reader)
    except OSError as err:
        raise CsvError(f"{path}: cannot read ({err.strerror})") from None
    if header is None or tuple(header) != FIX_COLUMNS:
        raise CsvError(
            f"{path}: not a gnss_fixes.csv: the header must be {','.join(FIX_COLUMNS)}; got "
            f"{','.join(header or [])[:200]}; rerun the estimator"
        )
    try:
        stamps = np.array([[int(r[0]), int(r[1]), int(r[5])] for r in rows], dtype=np.int64)
        geo = np.array([[float(x) for x in r[2:5]] for r in rows], dtype=np.float64)
        status = tuple(r[6] for r in rows)
    except (ValueError, IndexError, OverflowError) as err:
        raise CsvError(f"{path}: a row does not parse ({err}); rerun the estimator") from None
    bad = sorted(set(status) - set(FIX_STATUS))
    if bad:
        raise CsvError(f"{path}: unknown status {bad[0]!r}; expected one of {FIX_STATUS}")
    stamps = stamps.reshape(len(rows), 3)
    geo = geo.reshape(len(rows), 3)
    return FixTable(
        stamps[:, 0], stamps[:, 1], geo[:, 0], geo[:, 1], geo[:, 2], stamps[:, 2], status
    )


def load_truth(truth_csv: Path) -> tuple[Trajectory, dict[str, Any]]:
    """A simulated truth: ``truth.csv`` with its origin from the ``truth.json`` beside it."""
    truth_json = read_json_object(truth_csv.parent / "truth.json")
    o = truth_json["origin"]
    truth, _ = read_trajectory_csv(truth_csv, (o["lat_deg"], o["lon_deg"], o["alt_m"]))
    return truth, truth_json
