"""Exports of a run folder for the tools of the field: evo, Google Earth, GIS, Foxglove / RViz.

A run folder (smoother or baseline) holds ``trajectory.csv`` (:mod:`gnss_ins.io.trajectory`)
and ``summary.json`` (its ``origin``, ``estimator``, ``gps_outages`` and
``first_message_ns``); a smoother's folder may hold the baseline's in ``baseline/``. Its
*tracks* are the folder's own estimate, then the baseline's, then, when a truth is given,
the truth at the estimate's stamps (linear interpolation, as ``gnss-ins eval`` associates
them: :func:`gnss_ins.eval.metrics.trajectory_at`).

Formats (:data:`FORMATS`):

* ``tum``: ``timestamp x y z qx qy qz qw`` per row: seconds since the epoch (to the
  nanosecond), the position of a frame of the car (:data:`FRAMES`) in the run's local ENU
  frame (m, origin in ``summary.json``), and the unit quaternion of that frame (FLU) in ENU
  (REP 103), as ``evo_traj``, ``evo_ape`` and ``evo_rpe`` read it. One track: the folder's
  own estimate, named after it (``smoother.tum``, ``baseline.tum``: evo names a trajectory
  by its file), on the common output grid of both estimators; the truth goes to its own
  file (``*_truth.tum``), in the same frame and time base. ``fixes=True`` writes the GNSS
  fixes instead (``gnss_fixes.tum``: the antenna at each usable fix's time of validity as
  the estimator estimated it, the identity quaternion: a position reference for
  ``evo_ape`` on a real drive, against the estimate's ``antenna`` frame).
* ``kitti``: the same poses as 3×4 matrices ``[R | p]`` row-major, one per line (no time:
  with a truth, both files keep only the rows the truth covers, so line k matches line k).
* ``kml`` (simplekml): per track a ``gx:Track`` of WGS-84 lon/lat/alt with a time stamp per
  point, each track in its own style; placemarks at the start, the end and each GPS outage
  (a time span). Altitudes are written as the run has them (above mean sea level) and
  drawn clamped to the ground.
* ``gpx`` (gpxpy): GPX 1.1, one ``trk`` per track (lat, lon, elevation, time per point),
  waypoints at the start, the end and each outage.
* ``geojson`` (RFC 7946, plain JSON): per track a LineString; with ``points=True`` also a
  Point per row with ``time`` (ISO 8601 UTC), ``stamp_ns``, ``heading_deg``, ``speed_mps``
  and, where the run has them, the σ columns; coordinates ``[longitude, latitude,
  altitude]``.
* KML, GPX and GeoJSON also hold the GNSS fixes as their own layer (a point per usable fix
  at its time of validity, with its status: used, withheld, rejected).
* ``bag`` (ROS1 ``.bag``) and ``mcap`` (a ROS2 bag folder stored as mcap; Foxglove opens its
  ``.mcap`` file, ``ros2 bag play`` the folder), written with rosbags: per track
  ``/<track>/odometry`` (``nav_msgs/Odometry``) and ``/<track>/fix``
  (``sensor_msgs/NavSatFix``), header stamp and receive time the row's ``stamp_ns`` (the
  input's time base, so the bag plays beside the recording). Odometry: ``frame_id``
  :data:`ODOM_FRAME_ID` (the run's local ENU), ``child_frame_id`` the recording's IMU frame;
  pose covariance (x, y, z, rotation about x, y, z) with the smoother's marginal σ of
  east, north, up and heading on its diagonal; the twist in the body frame: linear from the
  velocity, angular from the attitude's change between rows. Rows of the covariances the
  run folder has no σ for are zero (unknown, as in sensor_msgs). NavSatFix: the IMU's
  latitude, longitude and altitude, ENU position covariance from the same σ
  (DIAGONAL_KNOWN) or zero (UNKNOWN). ``/gnss/fix``: the recorded fixes (NavSatFix, frame
  ``gnss_antenna``, stamped at their time of validity). ``/tf``: map → ``base_link`` (the
  folder's own estimate, per row); ``/tf_static``: ``base_link`` → ``imu_link`` (x_c and the
  mounting) and ``imu_link`` → ``gnss_antenna`` (the lever arm).

Frames (:data:`FRAMES`): ``imu_link`` the IMU (the estimators' body); ``base_link`` the car
(REP 105): the rear-axle centre — the centre of rotation x_c behind the IMU along the car's
forward axis, at the IMU's height — with the car's heading (the IMU turned by the estimated
mounting yaw and pitch: :func:`gnss_ins.conventions.mount_matrix`); ``antenna`` the GNSS
antenna (the IMU + the estimated lever arm, the IMU's attitude). The baseline estimates no
lever arm and no mounting pitch (0).

Every output is written aside and moved into place, and an existing one is only replaced
when asked.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.sax.saxutils import escape

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import (
    NS_PER_S,
    enu_R_flu_from_vn_ypr,
    quat_xyzw_from_matrix,
    so3_log,
    vn_ypr_from_enu_R_flu,
)
from gnss_ins.errors import ConfigError, InputError, OutputError
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.geo import LocalFrame
from gnss_ins.io.fixedtext import format_rows
from gnss_ins.io.jsonfile import read_json_object
from gnss_ins.io.output import target_name, write_text_file
from gnss_ins.io.trajectory import FixTable, read_fixes_csv, read_trajectory_csv
from gnss_ins.series import Trajectory

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

    from gnss_ins.io.writer import BagMessages, BagTopic

FloatArray = NDArray[np.float64]

FORMATS = ("tum", "kitti", "kml", "gpx", "geojson", "bag", "mcap")
"""Every format ``gnss-ins export`` writes."""

DEFAULT_NAMES = {
    "tum": "<estimator>.tum",
    "kitti": "<estimator>.kitti",
    "kml": "trajectory.kml",
    "gpx": "trajectory.gpx",
    "geojson": "trajectory.geojson",
    "bag": "trajectory.bag",
    "mcap": "trajectory_mcap",
}
"""The output's name in the run folder when no ``-o`` is given (:func:`default_output`)."""

FRAMES = ("imu_link", "base_link", "antenna")
"""The frames of the car a trajectory export can give (module docstring)."""

FIXES_NAME = "gnss_fixes"
"""The stem of the GNSS fixes' TUM export, and their track's name."""

ANTENNA_FRAME_ID = "gnss_antenna"
BASE_FRAME_ID = "base_link"

ODOM_FRAME_ID = "map"
"""The odometry's fixed frame: the run's local ENU frame (REP 105's map, REP 103's axes)."""

# KML colours are aabbggrr; the same hues as the report's figures.
_KML_COLORS = {"smoother": "ffb4781f", "baseline": "ff0e7fff", "truth": "ff2ca02c"}
_KML_OTHER = "ffbd6794"
_FIX_COLORS = {"used": "ff000000", "withheld": "ff2827d6", "rejected": "ff8c8c8c"}
_KML_WIDTH = {"smoother": 3, "baseline": 2, "truth": 2}
_COVARIANCE_TYPE_UNKNOWN = 0
_COVARIANCE_TYPE_DIAGONAL_KNOWN = 2


@dataclass(frozen=True)
class Mount:
    """The estimated frames of the car relative to the IMU (from ``summary.json``)."""

    x_c_m: float  # the IMU ahead of the rear-axle centre along the car's forward axis
    yaw_deg: float  # the IMU's mounting yaw and pitch in the car (gnss_ins/conventions.py)
    pitch_deg: float
    arm_m: tuple[float, float, float]  # the antenna in IMU axes (FLU)

    def car_R_imu(self) -> FloatArray:
        """IMU (FLU) vectors to car axes: the smoother's mounting matrix."""
        from gnss_ins.conventions import mount_matrix

        return mount_matrix(math.radians(self.yaw_deg), math.radians(self.pitch_deg))

    def imu_p_base(self) -> FloatArray:
        """The rear-axle centre in IMU axes."""
        out: FloatArray = self.car_R_imu().T @ np.array([-self.x_c_m, 0.0, 0.0])
        return out


def _mount_of(summary: dict[str, Any]) -> Mount:
    def num(key: str, default: float = 0.0) -> float:
        v = summary.get(key)
        return float(v) if isinstance(v, int | float) and math.isfinite(v) else default

    rpy = summary.get("imu_mounting_rpy_deg")
    pitch = float(rpy[1]) if isinstance(rpy, list) and len(rpy) == 3 else 0.0
    arm = summary.get("gnss_antenna_lever_arm_m")
    a = [float(v) for v in arm] if isinstance(arm, list) and len(arm) == 3 else [0.0] * 3
    return Mount(num("x_c_m"), num("imu_mounting_yaw_deg"), pitch, (a[0], a[1], a[2]))


@dataclass(frozen=True)
class Track:
    """One trajectory of a run: its name, rows, and σ columns (``sigma_*``) by name."""

    name: str
    trajectory: Trajectory
    sigma: dict[str, FloatArray] = field(default_factory=dict)
    mount: Mount | None = None  # where the frames of the car are (None: the truth)

    def enu_m(self, frame: LocalFrame) -> FloatArray:
        """Positions in ``frame`` (the stored ENU columns when the origins agree)."""
        t = self.trajectory
        if tuple(t.origin) == (frame.lat_deg, frame.lon_deg, frame.alt_m):
            return t.enu_m
        return frame.to_enu(t.lat_deg, t.lon_deg, t.alt_m)

    def enu_R_flu(self) -> FloatArray:
        """The body FLU -> ENU rotation of every row (N, 3, 3)."""
        t = self.trajectory
        return enu_R_flu_from_vn_ypr(t.heading_deg, t.pitch_deg, t.roll_deg)


@dataclass(frozen=True)
class Run:
    """A run folder read for export."""

    folder: Path
    frame: LocalFrame  # the run's local ENU frame
    tracks: list[Track]  # the folder's own estimate first, then its baseline's
    outages_ns: list[tuple[int, int]]  # GPS outage windows [start, end), ns since the epoch
    notes: list[str] = field(default_factory=list)
    fixes: FixTable | None = None  # the folder's gnss_fixes.csv


@dataclass(frozen=True)
class Exported:
    """What an export wrote, and what a user should know about it."""

    paths: list[Path]
    notes: list[str]


def _read_summary(folder: Path) -> dict[str, Any]:
    path = folder / "summary.json"
    if not path.exists():
        raise InputError(
            f"{folder}: not a run folder (no summary.json); give the folder that "
            "`gnss-ins smooth` or `gnss-ins baseline` wrote"
        )
    data = read_json_object(path)
    if not isinstance(data.get("origin"), dict):
        raise InputError(f"{path}: has no origin; rerun the estimator that wrote {folder}")
    return data


def _read_track(folder: Path, summary: dict[str, Any], notes: list[str]) -> Track:
    o = summary["origin"]
    try:
        origin = (float(o["lat_deg"]), float(o["lon_deg"]), float(o["alt_m"]))
    except (KeyError, TypeError, ValueError):
        raise InputError(
            f"{folder / 'summary.json'}: origin must have lat_deg, lon_deg and alt_m, got {o}"
        ) from None
    path = folder / "trajectory.csv"
    if not path.is_file():
        raise InputError(f"{folder}: has no trajectory.csv; rerun the estimator")
    traj, extra = read_trajectory_csv(path, origin)
    sigma = {k: v for k, v in extra.items() if k.startswith("sigma_")}
    track = Track(str(summary.get("estimator", folder.name)), traj, sigma, _mount_of(summary))
    cols = [traj.enu_m, traj.lat_deg, traj.lon_deg, traj.alt_m, traj.vel_enu_mps]
    cols += [traj.heading_deg, traj.pitch_deg, traj.roll_deg]
    ok = np.all(np.column_stack([np.isfinite(c) for c in cols]), axis=1)
    if not ok.all():
        bad = int((~ok).sum())
        notes.append(f"{path}: {bad} row{'s' * (bad != 1)} with a non-finite value left out")
        track = _rows(track, ok)
    if len(track.trajectory) == 0:
        raise InputError(f"{path}: has no complete rows; nothing to export")
    return track


def read_run(folder: Path) -> Run:
    """Read a run folder (module docstring) for export.

    Raises:
        InputError: the folder, its ``summary.json`` or its ``trajectory.csv`` is missing
            or unreadable.
    """
    if not folder.is_dir():
        raise InputError(f"{folder}: no such run folder; give a folder `gnss-ins smooth` wrote")
    summary = _read_summary(folder)
    notes: list[str] = []
    own = _read_track(folder, summary, notes)
    tracks = [own]
    if (folder / "baseline" / "summary.json").is_file():
        base = folder / "baseline"
        tracks.append(_read_track(base, _read_summary(base), notes))
    outages = summary.get("gps_outages") or []
    first_ns = summary.get("first_message_ns")
    windows: list[tuple[int, int]] = []
    if outages and not isinstance(first_ns, int):
        notes.append(
            f"{folder / 'summary.json'} has no first_message_ns (an older run folder): the "
            "GPS outages are not marked; rerun the estimator to mark them"
        )
    elif isinstance(first_ns, int):
        try:
            for w in outages:
                start = first_ns + round(float(w["start_s"]) * NS_PER_S)
                windows.append((start, start + round(float(w["duration_s"]) * NS_PER_S)))
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{folder / 'summary.json'}: gps_outages must be a list of "
                f"{{start_s, duration_s}}, got {outages!r:.200}; rerun the estimator"
            ) from None
    frame = LocalFrame(*own.trajectory.origin)
    fixes = None
    if (folder / "gnss_fixes.csv").is_file():
        fixes = read_fixes_csv(folder / "gnss_fixes.csv")
    else:
        notes.append(f"{folder} has no gnss_fixes.csv (an older run folder): no GNSS fixes layer")
    return Run(folder, frame, tracks, windows, notes, fixes)


def truth_track(run: Run, truth: Trajectory) -> tuple[Track, int]:
    """The truth at the run's own stamps that it covers, in the run's frame, and how many
    of the run's rows it leaves out (outside the truth's time span)."""
    est = run.tracks[0].trajectory
    inside = (est.stamp_ns >= truth.stamp_ns[0]) & (est.stamp_ns <= truth.stamp_ns[-1])
    stamps = est.stamp_ns[inside]
    if stamps.size == 0:
        raise InputError(
            "the truth does not overlap the run in time; give the truth.csv of the drive "
            f"that {run.folder} was made from"
        )
    pos, heading = trajectory_at(truth, stamps, run.frame)
    q = stamps.astype(np.float64)
    tq = truth.stamp_ns.astype(np.float64)

    def at(x: FloatArray) -> FloatArray:
        out: FloatArray = np.interp(q, tq, x)
        return out

    lat, lon, alt = run.frame.to_geodetic(pos)
    vel = np.column_stack([at(truth.vel_enu_mps[:, k]) for k in range(3)])
    traj = Trajectory(
        stamps,
        pos,
        lat,
        lon,
        alt,
        vel,
        heading,
        at(truth.pitch_deg),
        at(truth.roll_deg),
        (run.frame.lat_deg, run.frame.lon_deg, run.frame.alt_m),
    )
    return Track("truth", traj), int((~inside).sum())


def frame_track(track: Track, frame_id: str) -> Track:
    """The track in one of :data:`FRAMES` (module docstring); ``imu_link`` returns it.

    Raises:
        ConfigError: an unknown frame, or a frame of the car for a track without a mount.
    """
    if frame_id not in FRAMES:
        raise ConfigError(f"unknown frame {frame_id!r}; expected one of {', '.join(FRAMES)}")
    if frame_id == "imu_link":
        return track
    if track.mount is None:
        raise ConfigError(f"the {track.name} has no {frame_id}: only the estimates have one")
    t = track.trajectory
    R = track.enu_R_flu()
    w_body = _angular_rate_body(R, t.stamp_ns)
    if frame_id == "base_link":
        r = track.mount.imu_p_base()
        R_out = R @ track.mount.car_R_imu().T  # enu_R_car
    else:
        r = np.array(track.mount.arm_m)
        R_out = R
    p = t.enu_m + np.einsum("nij,j->ni", R, r)
    v = t.vel_enu_mps + np.einsum("nij,nj->ni", R, np.cross(w_body, r))
    frame = LocalFrame(*t.origin)
    lat, lon, alt = frame.to_geodetic(p)
    yaw, pitch, roll = vn_ypr_from_enu_R_flu(R_out)
    traj = Trajectory(t.stamp_ns, p, lat, lon, alt, v, np.mod(yaw, 360.0), pitch, roll, t.origin)
    return Track(track.name, traj, track.sigma, track.mount)


def frame_name(track: Track, frame_id: str) -> str:
    """The file stem of a track's TUM / KITTI export: ``smoother``, ``smoother_base_link``."""
    return track.name if frame_id == "imu_link" else f"{track.name}_{frame_id}"


def _reference_fixes(run: Run) -> FixTable:
    """The fixes that are a position reference (every one with a position), in time order
    of validity.

    Raises:
        InputError: the run folder has no gnss_fixes.csv, or no fix with a position.
    """
    f = run.fixes
    if f is None:
        raise InputError(
            f"{run.folder} has no gnss_fixes.csv; rerun the estimator to export its fixes"
        )
    keep = ~f.where("unusable") & np.isfinite(f.lat_deg) & np.isfinite(f.lon_deg)
    order = np.argsort(f.valid_ns[keep], kind="stable")
    idx = np.flatnonzero(keep)[order]
    if idx.size == 0:
        raise InputError(f"{run.folder / 'gnss_fixes.csv'}: no fix with a position")
    return FixTable(
        f.stamp_ns[idx],
        f.valid_ns[idx],
        f.lat_deg[idx],
        f.lon_deg[idx],
        np.nan_to_num(f.alt_m[idx], nan=run.frame.alt_m),
        f.fix_quality[idx],
        tuple(f.status[i] for i in idx),
    )


def fixes_tum_text(run: Run) -> str:
    """The GNSS fixes as a TUM reference (module docstring): the antenna in the run's ENU at
    each fix's time of validity, the identity quaternion (a fix has no attitude)."""
    f = _reference_fixes(run)
    p = run.frame.to_enu(f.lat_deg, f.lon_deg, f.alt_m)
    lines = [
        f"# gnss-ins {FIXES_NAME}: the GNSS antenna (the fixes) in local ENU at origin lat "
        f"{run.frame.lat_deg:.9f} lon {run.frame.lon_deg:.9f} alt {run.frame.alt_m:.3f} m, at "
        "each fix's time of validity as estimated (receive stamp - latency); no attitude "
        "(identity quaternion): compare positions only (evo_ape's default)",
        "# timestamp x y z qx qy qz qw",
    ]
    sec, ns = np.divmod(f.valid_ns, NS_PER_S)  # seconds.nanoseconds, floored
    rows = format_rows("%d.%09d %.4f %.4f %.4f 0 0 0 1\n", [sec, ns, *p[:, :3].T])
    return "\n".join(lines) + "\n" + rows


# --- text formats --------------------------------------------------------------------------


def tum_text(track: Track, frame: LocalFrame, frame_id: str = "imu_link") -> str:
    """The track as a TUM trajectory in ``frame`` (module docstring), with a header comment
    naming the car's frame it gives (``frame_id``, :data:`FRAMES`)."""
    p = track.enu_m(frame)
    q = quat_xyzw_from_matrix(track.enu_R_flu())
    lines = [
        f"# gnss-ins {track.name}: {frame_id} in local ENU at origin lat {frame.lat_deg:.9f} "
        f"lon {frame.lon_deg:.9f} alt {frame.alt_m:.3f} m; quaternion of {frame_id} (FLU) "
        "in ENU",
        "# timestamp x y z qx qy qz qw",
    ]
    sec, ns = np.divmod(track.trajectory.stamp_ns, NS_PER_S)  # seconds.nanoseconds, floored
    row = "%d.%09d %.4f %.4f %.4f %.9f %.9f %.9f %.9f\n"
    return "\n".join(lines) + "\n" + format_rows(row, [sec, ns, *p[:, :3].T, *q.T])


def kitti_text(track: Track, frame: LocalFrame) -> str:
    """The track as KITTI poses ``[R | p]`` (3×4 row-major per line) in ``frame``."""
    p = track.enu_m(frame)
    R = track.enu_R_flu()
    M = np.concatenate([R, p[:, :, None]], axis=2).reshape(len(p), 12)
    return "".join(" ".join(f"{x:.9g}" for x in row) + "\n" for row in M)


def _iso_all(stamp_ns: NDArray[np.int64]) -> list[str]:
    """ISO 8601 UTC to the millisecond (truncated), e.g. ``2024-03-24T18:09:00.245Z``."""
    text = np.datetime_as_string(
        np.asarray(stamp_ns, dtype=np.int64).astype("datetime64[ns]"), unit="ms", timezone="UTC"
    )
    out: list[str] = text.tolist()
    return out


def _iso(stamp_ns: int) -> str:
    return _iso_all(np.array([stamp_ns], dtype=np.int64))[0]


def _datetime(stamp_ns: int) -> datetime:
    sec, ns = divmod(int(stamp_ns), NS_PER_S)
    return datetime.fromtimestamp(sec, tz=UTC).replace(microsecond=ns // 1000)


def _position_at(track: Track, stamp_ns: int) -> tuple[float, float, float]:
    """(lon, lat, alt) of the track at a stamp (linear; clamped to its ends)."""
    t = track.trajectory
    q = float(stamp_ns - t.stamp_ns[0])
    ts = (t.stamp_ns - t.stamp_ns[0]).astype(np.float64)
    return (
        float(np.interp(q, ts, t.lon_deg)),
        float(np.interp(q, ts, t.lat_deg)),
        float(np.interp(q, ts, t.alt_m)),
    )


def _markers(run: Run) -> list[tuple[str, str, int, int]]:
    """(name, description, start_ns, end_ns) of the start, the end and each GPS outage."""
    t = run.tracks[0].trajectory
    first, last = int(t.stamp_ns[0]), int(t.stamp_ns[-1])
    out = [
        ("start", f"{run.tracks[0].name} starts, {_iso(first)}", first, first),
        ("end", f"{run.tracks[0].name} ends, {_iso(last)}", last, last),
    ]
    for k, (a, b) in enumerate(run.outages_ns, start=1):
        out.append(
            (
                f"GPS outage {k}",
                f"fixes withheld from {_iso(a)} to {_iso(b)} ({(b - a) / NS_PER_S:g} s)",
                a,
                b,
            )
        )
    return out


def kml_text(run: Run, tracks: list[Track]) -> str:
    """The tracks as one KML document (module docstring)."""
    import simplekml  # only the KML export needs it

    kml = simplekml.Kml(name=f"gnss-ins: {target_name(run.folder)}")
    kml.document.description = (
        f"{', '.join(t.name for t in tracks)}; the IMU's position, WGS-84 (altitude as "
        "the run has it, above mean sea level)"
    )
    for tr in tracks:
        style = simplekml.Style()
        style.linestyle.color = _KML_COLORS.get(tr.name, _KML_OTHER)
        style.linestyle.width = _KML_WIDTH.get(tr.name, 2)
        style.iconstyle.color = style.linestyle.color
        folder = kml.newfolder(name=tr.name)
        track = folder.newgxtrack(name=f"{tr.name} trajectory")  # its points: below
        track.altitudemode = simplekml.AltitudeMode.clamptoground
        track.style = style
    marks = kml.newfolder(name="markers")
    for name, text, a, b in _markers(run):
        lon, lat, alt = _position_at(tracks[0], a)
        pt = marks.newpoint(name=name, description=text, coords=[(lon, lat, alt)])
        if a == b:
            pt.timestamp.when = _iso(a)
        else:
            pt.timespan.begin, pt.timespan.end = _iso(a), _iso(b)
    # Not pretty-printed: simplekml does that through minidom, 3x slower than the rest.
    out: str = kml.kml(format=False)
    # Each gx:Track's points go in as text, where simplekml writes them (right after the
    # opening tag, one per track in the order of ``tracks``: simplekml escapes "<" in names).
    parts = out.split(_GX_TRACK)
    if len(parts) != len(tracks) + 1:
        raise OutputError(f"KML: {len(parts) - 1} gx:Track elements for {len(tracks)} tracks")
    out = parts[0] + "".join(
        _GX_TRACK + _gx_track_points(tr.trajectory) + rest
        for tr, rest in zip(tracks, parts[1:], strict=True)
    )
    if run.fixes is not None:  # the fixes' own folder, written here: one Placemark a fix
        end = out.rindex("</Document>")
        out = out[:end] + _kml_fixes_folder(_reference_fixes(run)) + out[end:]
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + out + "\n"


_GX_TRACK = "<gx:Track>"


def _gx_track_points(t: Trajectory) -> str:
    """A gx:Track's ``<when>`` and ``<gx:coord>`` elements, as simplekml writes them (the
    same text: lon and lat rounded to 9 decimals, alt to 3, each as Python prints it).
    Formatted directly: through simplekml's objects 36 000 points cost 0.3 s, as text 40 ms."""
    whens = "".join([f"<when>{w}</when>" for w in _iso_all(t.stamp_ns)])
    lon_lat_alt = np.column_stack(
        [np.round(t.lon_deg, 9), np.round(t.lat_deg, 9), np.round(t.alt_m, 3)]
    )
    coords = ("<gx:coord>%r %r %r</gx:coord>" * len(lon_lat_alt)) % tuple(
        lon_lat_alt.ravel().tolist()
    )
    return whens + coords


def _kml_fixes_folder(f: FixTable) -> str:
    """The GNSS fixes as a KML folder: a point a fix at its time of validity, coloured by
    what the estimator did with it. Formatted directly: through simplekml a drive's 3600
    fixes cost 0.5 s, as text 10 ms."""
    styles = "".join(
        f'<Style id="gnss-fix-{status}"><IconStyle><color>{color}</color><scale>0.4</scale>'
        "<Icon><href>http://maps.google.com/mapfiles/kml/shapes/shaded_dot.png</href></Icon>"
        "</IconStyle><LabelStyle><scale>0</scale></LabelStyle></Style>"
        for status, color in _FIX_COLORS.items()
    )
    valid = _iso_all(f.valid_ns)
    received = _iso_all(f.stamp_ns)
    lon = np.round(f.lon_deg, 9).tolist()
    lat = np.round(f.lat_deg, 9).tolist()
    marks = "".join(
        f"<Placemark><name></name><description>fix {escape(str(st))}, received {rc}"
        f"</description><TimeStamp><when>{vd}</when></TimeStamp>"
        f"<styleUrl>#gnss-fix-{escape(str(st))}</styleUrl>"
        f"<Point><coordinates>{lo},{la}</coordinates></Point></Placemark>"
        for st, rc, vd, lo, la in zip(f.status, received, valid, lon, lat, strict=True)
    )
    return (
        "<Folder><name>GNSS fixes</name><description>the recorded fixes (the antenna) at "
        f"their time of validity as estimated</description>{styles}{marks}</Folder>"
    )


def gpx_text(run: Run, tracks: list[Track]) -> str:
    """The tracks as one GPX 1.1 document (module docstring)."""
    import gpxpy.gpx  # only the GPX export needs it

    gpx = gpxpy.gpx.GPX()
    gpx.name = f"gnss-ins: {target_name(run.folder)}"
    gpx.creator = "gnss-ins"
    for name, text, a, _ in _markers(run):
        lon, lat, alt = _position_at(tracks[0], a)
        gpx.waypoints.append(
            gpxpy.gpx.GPXWaypoint(
                lat, lon, elevation=round(alt, 3), time=_datetime(a), name=name, description=text
            )
        )
    if run.fixes is not None:
        f = _reference_fixes(run)
        for k in range(len(f)):
            gpx.waypoints.append(
                gpxpy.gpx.GPXWaypoint(
                    round(float(f.lat_deg[k]), 9),
                    round(float(f.lon_deg[k]), 9),
                    elevation=round(float(f.alt_m[k]), 3),
                    time=_datetime(int(f.valid_ns[k])),
                    name=f"fix {k + 1}",
                    description=f"GNSS fix, {f.status[k]}",
                    type=f"{FIXES_NAME}: {f.status[k]}",
                )
            )
    for tr in tracks:
        t = tr.trajectory
        trk = gpxpy.gpx.GPXTrack(name=tr.name)
        seg = gpxpy.gpx.GPXTrackSegment()
        seg.points = [
            gpxpy.gpx.GPXTrackPoint(la, lo, elevation=al, time=_datetime(s))
            for la, lo, al, s in zip(
                np.round(t.lat_deg, 9).tolist(),
                np.round(t.lon_deg, 9).tolist(),
                np.round(t.alt_m, 3).tolist(),
                t.stamp_ns.tolist(),
                strict=True,
            )
        ]
        trk.segments.append(seg)
        gpx.tracks.append(trk)
    out: str = gpx.to_xml(version="1.1")
    return out


def _finite(x: float, digits: int) -> float | None:
    return round(x, digits) if math.isfinite(x) else None


def geojson_data(run: Run, tracks: list[Track], *, points: bool = False) -> dict[str, Any]:
    """The tracks as a GeoJSON FeatureCollection (RFC 7946; module docstring): a
    LineString per track, a Point per row too with ``points``, the fixes, the markers."""
    features: list[dict[str, Any]] = []
    for tr in tracks:
        t = tr.trajectory
        coords = np.column_stack(
            [np.round(t.lon_deg, 9), np.round(t.lat_deg, 9), np.round(t.alt_m, 3)]
        ).tolist()
        first, last = int(t.stamp_ns[0]), int(t.stamp_ns[-1])
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {
                    "track": tr.name,
                    "start_time": _iso(first),
                    "end_time": _iso(last),
                    "rows": len(t),
                },
            }
        )
        if not points:
            continue
        speed = np.linalg.norm(t.vel_enu_mps[:, :2], axis=1)
        times = _iso_all(t.stamp_ns)
        for k, stamp in enumerate(t.stamp_ns.tolist()):
            props: dict[str, Any] = {
                "track": tr.name,
                "time": times[k],
                "stamp_ns": stamp,
                "heading_deg": _finite(float(t.heading_deg[k]), 4),
                "speed_mps": _finite(float(speed[k]), 4),
            }
            for name, col in tr.sigma.items():
                props[name] = _finite(float(col[k]), 5)
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": coords[k]},
                    "properties": props,
                }
            )
    if run.fixes is not None:
        f = _reference_fixes(run)
        times = _iso_all(f.valid_ns)
        for k in range(len(f)):
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "Point",
                        "coordinates": [
                            round(float(f.lon_deg[k]), 9),
                            round(float(f.lat_deg[k]), 9),
                            round(float(f.alt_m[k]), 3),
                        ],
                    },
                    "properties": {
                        "layer": FIXES_NAME,
                        "time": times[k],
                        "received_ns": int(f.stamp_ns[k]),
                        "status": f.status[k],
                    },
                }
            )
    for name, text, a, b in _markers(run):
        lon, lat, alt = _position_at(tracks[0], a)
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [lon, lat, round(alt, 3)]},
                "properties": {
                    "marker": name,
                    "description": text,
                    "start_time": _iso(a),
                    "end_time": _iso(b),
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


# --- bags ----------------------------------------------------------------------------------


def _angular_rate_body(R: FloatArray, stamp_ns: NDArray[np.int64]) -> FloatArray:
    """Body rates (rad/s) from the attitude's change between rows (centred where possible)."""
    n = len(R)
    if n < 2:
        return np.zeros((n, 3))
    rel = np.swapaxes(R[:-1], 1, 2) @ R[1:]  # R_kᵀ R_{k+1}
    dt = np.diff(stamp_ns).astype(np.float64) / NS_PER_S
    w = so3_log(rel) / dt[:, None]  # the rate over each gap between rows
    out = np.empty((n, 3))
    out[0], out[-1] = w[0], w[-1]
    out[1:-1] = 0.5 * (w[:-1] + w[1:])
    return out


def _covariances(track: Track) -> tuple[FloatArray, FloatArray]:
    """Pose covariances (N, 36) and NavSatFix position covariances (N, 9) from the σ."""
    n = len(track.trajectory)
    pose = np.zeros((n, 6, 6))
    fix = np.zeros((n, 3, 3))
    for k, name in enumerate(("sigma_east_m", "sigma_north_m", "sigma_up_m")):
        if name in track.sigma:
            pose[:, k, k] = fix[:, k, k] = track.sigma[name] ** 2
    if "sigma_heading_deg" in track.sigma:
        pose[:, 5, 5] = np.radians(track.sigma["sigma_heading_deg"]) ** 2
    return pose.reshape(n, 36), fix.reshape(n, 9)


def _track_topics(run: Run, track: Track, msgs: BagMessages) -> list[BagTopic]:
    from gnss_ins.io.writer import IMU_FRAME_ID, BagTopic

    ty = msgs.types
    t = track.trajectory
    p = track.enu_m(run.frame)
    R = track.enu_R_flu()
    q = quat_xyzw_from_matrix(R)
    v_body = np.einsum("nji,nj->ni", R, t.vel_enu_mps)
    w_body = _angular_rate_body(R, t.stamp_ns)
    pose_cov, fix_cov = _covariances(track)
    fix_type = (
        _COVARIANCE_TYPE_DIAGONAL_KNOWN
        if all(k in track.sigma for k in ("sigma_east_m", "sigma_north_m"))
        else _COVARIANCE_TYPE_UNKNOWN
    )
    zeros36 = np.zeros(36)

    def vec(cls: str, x: FloatArray) -> Msg:
        return ty[cls](x=float(x[0]), y=float(x[1]), z=float(x[2]))

    def odometry() -> Iterator[tuple[int, Msg]]:
        for k, stamp in enumerate(t.stamp_ns.tolist()):
            pose = ty["geometry_msgs/msg/Pose"](
                position=vec("geometry_msgs/msg/Point", p[k]),
                orientation=ty["geometry_msgs/msg/Quaternion"](
                    x=float(q[k, 0]), y=float(q[k, 1]), z=float(q[k, 2]), w=float(q[k, 3])
                ),
            )
            twist = ty["geometry_msgs/msg/Twist"](
                linear=vec("geometry_msgs/msg/Vector3", v_body[k]),
                angular=vec("geometry_msgs/msg/Vector3", w_body[k]),
            )
            yield (
                stamp,
                ty["nav_msgs/msg/Odometry"](
                    header=msgs.header(stamp, ODOM_FRAME_ID, k),
                    child_frame_id=IMU_FRAME_ID,
                    pose=ty["geometry_msgs/msg/PoseWithCovariance"](
                        pose=pose, covariance=pose_cov[k]
                    ),
                    twist=ty["geometry_msgs/msg/TwistWithCovariance"](
                        twist=twist, covariance=zeros36
                    ),
                ),
            )

    def navsat() -> Iterator[tuple[int, Msg]]:
        return _navsat_messages(
            msgs, t.stamp_ns, t.lat_deg, t.lon_deg, t.alt_m, IMU_FRAME_ID, fix_cov, fix_type
        )

    return [
        BagTopic(f"/{track.name}/odometry", "nav_msgs/msg/Odometry", odometry()),
        BagTopic(f"/{track.name}/fix", "sensor_msgs/msg/NavSatFix", navsat()),
    ]


def _transform(msgs: BagMessages, stamp: int, parent: str, child: str, p: Any, q: Any) -> Msg:
    ty = msgs.types
    return ty["geometry_msgs/msg/TransformStamped"](
        header=msgs.header(stamp, parent, 0),
        child_frame_id=child,
        transform=ty["geometry_msgs/msg/Transform"](
            translation=ty["geometry_msgs/msg/Vector3"](
                x=float(p[0]), y=float(p[1]), z=float(p[2])
            ),
            rotation=ty["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        ),
    )


def _tf_topics(run: Run, track: Track, msgs: BagMessages) -> list[BagTopic]:
    """``/tf`` map → base_link per row and ``/tf_static`` base_link → imu_link → antenna."""
    from gnss_ins.io.writer import IMU_FRAME_ID, BagTopic

    mount = track.mount
    if mount is None:
        return []
    base = frame_track(track, "base_link")
    p = base.enu_m(run.frame)
    q = quat_xyzw_from_matrix(base.enu_R_flu())
    tf = msgs.types["tf2_msgs/msg/TFMessage"]

    def dynamic() -> Iterator[tuple[int, Msg]]:
        for k, stamp in enumerate(base.trajectory.stamp_ns.tolist()):
            yield (
                stamp,
                tf(transforms=[_transform(msgs, stamp, ODOM_FRAME_ID, BASE_FRAME_ID, p[k], q[k])]),
            )

    first = int(base.trajectory.stamp_ns[0])
    imu_R = mount.car_R_imu()  # base_link_R_imu_link
    static = tf(
        transforms=[
            _transform(
                msgs,
                first,
                BASE_FRAME_ID,
                IMU_FRAME_ID,
                -imu_R @ mount.imu_p_base(),
                quat_xyzw_from_matrix(imu_R[None])[0],
            ),
            _transform(msgs, first, IMU_FRAME_ID, ANTENNA_FRAME_ID, mount.arm_m, (0, 0, 0, 1)),
        ]
    )
    return [
        BagTopic("/tf", "tf2_msgs/msg/TFMessage", dynamic()),
        BagTopic("/tf_static", "tf2_msgs/msg/TFMessage", iter([(first, static)])),
    ]


def _fix_topic(run: Run, msgs: BagMessages) -> list[BagTopic]:
    """``/gnss/fix``: the recorded fixes with a position, stamped at their time of validity."""
    from gnss_ins.io.writer import BagTopic

    if run.fixes is None:
        return []
    f = _reference_fixes(run)
    unknown = np.zeros((len(f), 9))
    fixes = _navsat_messages(
        msgs, f.valid_ns, f.lat_deg, f.lon_deg, f.alt_m, ANTENNA_FRAME_ID, unknown,
        _COVARIANCE_TYPE_UNKNOWN,
    )  # fmt: skip
    return [BagTopic("/gnss/fix", "sensor_msgs/msg/NavSatFix", fixes)]


def _navsat_messages(
    msgs: BagMessages,
    stamp_ns: NDArray[np.int64],
    lat_deg: FloatArray,
    lon_deg: FloatArray,
    alt_m: FloatArray,
    frame_id: str,
    covariance: FloatArray,
    covariance_type: int,
) -> Iterator[tuple[int, Msg]]:
    """``sensor_msgs/NavSatFix`` messages (a GPS fix) of positions in ``frame_id``, each
    with its row of ``covariance`` (N, 9)."""
    ty = msgs.types
    status = ty["sensor_msgs/msg/NavSatStatus"](status=0, service=1)  # a fix, GPS
    for k, stamp in enumerate(stamp_ns.tolist()):
        yield (
            stamp,
            ty["sensor_msgs/msg/NavSatFix"](
                header=msgs.header(stamp, frame_id, k),
                status=status,
                latitude=float(lat_deg[k]),
                longitude=float(lon_deg[k]),
                altitude=float(alt_m[k]),
                position_covariance=covariance[k],
                position_covariance_type=covariance_type,
            ),
        )


def write_odometry_bag(
    run: Run, tracks: list[Track], path: Path, fmt: str, *, overwrite: bool = False
) -> None:
    """The tracks as a ROS1 bag (``fmt`` "bag") or a ROS2 mcap bag folder ("mcap"), with
    the fixes and the folder's own estimate's frames (module docstring)."""
    from gnss_ins.io.writer import write_topics

    def topics(msgs: BagMessages) -> list[BagTopic]:
        out = [topic for tr in tracks for topic in _track_topics(run, tr, msgs)]
        return out + _tf_topics(run, tracks[0], msgs) + _fix_topic(run, msgs)

    write_topics(path, "ros1" if fmt == "bag" else "mcap", topics, overwrite=overwrite)


# --- writing -------------------------------------------------------------------------------


def _check_output(path: Path, overwrite: bool) -> None:
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise OutputError(f"{path}: exists already; pass --overwrite or choose another -o")
    if not path.parent.is_dir():
        raise OutputError(f"{path}: its folder does not exist; create it first")


def _write_text(path: Path, text: str, overwrite: bool) -> Path:
    """Write ``text`` beside ``path`` and move it into place (never half-written)."""
    _check_output(path, overwrite)
    return write_text_file(path, text, overwrite=overwrite)


def truth_path(output: Path) -> Path:
    """Where a TUM / KITTI export puts the truth: ``<name>_truth<suffix>`` beside it."""
    return output.with_name(f"{output.stem}_truth{output.suffix}")


def default_output(run: Run, fmt: str, frame_id: str = "imu_link", fixes: bool = False) -> Path:
    """Where an export goes without ``-o``: ``<estimator>[_<frame>].tum`` / ``.kitti``
    (``gnss_fixes.tum`` for the fixes), else :data:`DEFAULT_NAMES`, in the run folder."""
    if fmt in ("tum", "kitti"):
        stem = FIXES_NAME if fixes else frame_name(run.tracks[0], frame_id)
        return run.folder / f"{stem}.{fmt}"
    return run.folder / DEFAULT_NAMES[fmt]


def export_run(
    folder: Path,
    fmt: str,
    output: Path | None = None,
    *,
    truth: Trajectory | None = None,
    frame_id: str = "imu_link",
    fixes: bool = False,
    points: bool = False,
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Exported:
    """``gnss-ins export``: write the run folder's tracks in ``fmt`` (module docstring).

    Args:
        folder: the run folder.
        fmt: one of :data:`FORMATS`.
        output: the file (a bag folder for ``mcap``); default: :func:`default_output`.
        truth: a simulated drive's truth (``gnss_ins.io.trajectory.load_truth``): also exported,
            at the run's stamps and in its frame (TUM / KITTI: to :func:`truth_path`).
        frame_id: tum / kitti: the car's frame to give (:data:`FRAMES`).
        fixes: tum: the GNSS fixes instead of the estimate (a reference for evo).
        points: geojson: a Point per row besides each track's LineString.
        overwrite: replace existing outputs.
        progress: receives a line per stage.

    Raises:
        ConfigError: an unknown format or frame, or ``fixes`` with another format than tum.
        InputError: the run folder cannot be read, or the truth does not overlap it, or
        ``fixes`` and the folder has none. OutputError: an output exists (and not
        ``overwrite``) or its folder is missing.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; expected one of {', '.join(FORMATS)}")
    if frame_id not in FRAMES:
        raise ConfigError(f"unknown frame {frame_id!r}; expected one of {', '.join(FRAMES)}")
    if fixes and fmt != "tum":
        raise ConfigError(
            f"--fixes writes a TUM reference; with --format {fmt} the fixes are in the "
            "file already (kml, gpx, geojson: their own layer; bag, mcap: /gnss/fix)"
        )
    say = progress or (lambda _line: None)
    run = read_run(folder)
    say(f"read {folder}: " + ", ".join(f"{t.name} ({len(t.trajectory)} rows)" for t in run.tracks))
    out = output if output is not None else default_output(run, fmt, frame_id, fixes)
    say(f"writing {fmt} to {out}")
    return _export(run, fmt, out, truth, overwrite, frame_id, fixes, points)


def _export(
    run: Run,
    fmt: str,
    out: Path,
    truth: Trajectory | None,
    overwrite: bool,
    frame_id: str = "imu_link",
    fixes: bool = False,
    points: bool = False,
) -> Exported:
    notes = list(run.notes)
    tracks = list(run.tracks)
    truth_tr: Track | None = None
    if fixes:
        return Exported([_write_text(out, fixes_tum_text(run), overwrite)], notes)
    if truth is not None:
        truth_tr, left_out = truth_track(run, truth)
        if left_out:
            notes.append(
                f"{left_out} of the run's {len(run.tracks[0].trajectory)} rows are outside "
                "the truth's time span: the truth has no row for them"
            )
        tracks.append(truth_tr)
    paths: list[Path] = []
    if fmt in ("tum", "kitti"):
        own = frame_track(run.tracks[0], frame_id)
        if truth_tr is not None and frame_id != "imu_link":
            raise ConfigError(
                f"the truth is the IMU's: export it with the imu_link frame, not {frame_id}"
            )
        if truth_tr is not None:
            _check_output(truth_path(out), overwrite)
            if fmt == "kitti":  # no stamps: keep the rows both have, line for line
                keep = np.isin(own.trajectory.stamp_ns, truth_tr.trajectory.stamp_ns)
                own = _rows(own, keep)
        if fmt == "tum":
            paths.append(_write_text(out, tum_text(own, run.frame, frame_id), overwrite))
            if truth_tr is not None:
                paths.append(_write_text(truth_path(out), tum_text(truth_tr, run.frame), overwrite))
        else:
            paths.append(_write_text(out, kitti_text(own, run.frame), overwrite))
            if truth_tr is not None:
                paths.append(
                    _write_text(truth_path(out), kitti_text(truth_tr, run.frame), overwrite)
                )
        if len(run.tracks) > 1:
            notes.append(
                f"{fmt} holds one trajectory: the {own.name}'s (the baseline's is its own "
                f"folder's {run.tracks[1].name}.{fmt}, on the same time grid)"
            )
    elif fmt == "kml":
        paths.append(_write_text(out, kml_text(run, tracks), overwrite))
    elif fmt == "gpx":
        paths.append(_write_text(out, gpx_text(run, tracks), overwrite))
    elif fmt == "geojson":
        data = geojson_data(run, tracks, points=points)
        text = json.dumps(data, allow_nan=False, separators=(",", ":"))
        paths.append(_write_text(out, text + "\n", overwrite))
    else:
        _check_output(out, overwrite)
        write_odometry_bag(run, tracks, out, fmt, overwrite=overwrite)
        paths.append(out)
    return Exported(paths, notes)


def _rows(track: Track, keep: NDArray[np.bool_]) -> Track:
    t = track.trajectory
    traj = Trajectory(
        t.stamp_ns[keep],
        t.enu_m[keep],
        t.lat_deg[keep],
        t.lon_deg[keep],
        t.alt_m[keep],
        t.vel_enu_mps[keep],
        t.heading_deg[keep],
        t.pitch_deg[keep],
        t.roll_deg[keep],
        t.origin,
    )
    return Track(track.name, traj, {k: v[keep] for k, v in track.sigma.items()})


def write_default_exports(folder: Path) -> list[Path]:
    """Write what every run folder gets (TUM of the IMU and of base_link, the fixes' TUM
    when the folder has them, and the KML) into a run folder that has its
    ``trajectory.csv`` and ``summary.json``; returns their paths."""
    run = read_run(folder)
    jobs = [("tum", "imu_link", False), ("tum", "base_link", False)]
    if run.fixes is not None:
        jobs.append(("tum", "imu_link", True))
    jobs.append(("kml", "imu_link", False))
    paths: list[Path] = []
    for fmt, frame_id, fixes in jobs:
        out = default_output(run, fmt, frame_id, fixes)
        paths += _export(run, fmt, out, None, True, frame_id, fixes).paths
    return paths
