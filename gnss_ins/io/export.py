"""Exports of a run folder for the tools of the field: evo, Google Earth, GIS, Foxglove / RViz.

A run folder (smoother or baseline) holds ``trajectory.csv`` (:mod:`gnss_ins.io.trajectory`)
and ``summary.json`` (its ``origin``, ``estimator``, ``gps_outages`` and
``first_message_ns``); a smoother's folder may hold the baseline's in ``baseline/``. Its
*tracks* are the folder's own estimate, then the baseline's, then, when a truth is given,
the truth at the estimate's stamps (linear interpolation, as ``gnss-ins eval`` associates
them: :func:`gnss_ins.eval.metrics.trajectory_at`).

Formats (:data:`FORMATS`):

* ``tum``: ``timestamp x y z qx qy qz qw`` per row: seconds since the epoch (to the
  nanosecond), the IMU's position in the run's local ENU frame (m, origin in
  ``summary.json``), and the unit quaternion of the IMU body FLU in ENU (REP 103), as
  ``evo_traj``, ``evo_ape`` and ``evo_rpe`` read it. One track: the folder's own estimate;
  the truth goes to its own file (``*_truth.tum``), in the same frame and time base.
* ``kitti``: the same poses as 3×4 matrices ``[R | p]`` row-major, one per line (no time:
  with a truth, both files keep only the rows the truth covers, so line k matches line k).
* ``kml`` (simplekml): per track a ``gx:Track`` of WGS-84 lon/lat/alt with a time stamp per
  point, each track in its own style; placemarks at the start, the end and each GPS outage
  (a time span). Altitudes are written as the run has them (above mean sea level) and
  drawn clamped to the ground.
* ``gpx`` (gpxpy): GPX 1.1, one ``trk`` per track (lat, lon, elevation, time per point),
  waypoints at the start, the end and each outage.
* ``geojson`` (RFC 7946, plain JSON): per track a LineString, then a Point per row with
  ``time`` (ISO 8601 UTC), ``stamp_ns``, ``heading_deg``, ``speed_mps`` and, where the run has
  them, the σ columns; coordinates ``[longitude, latitude, altitude]``.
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
  (DIAGONAL_KNOWN) or zero (UNKNOWN).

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

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import NS_PER_S, enu_R_flu_from_vn_ypr, quat_xyzw_from_matrix
from gnss_ins.errors import ConfigError, InputError, OutputError
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.geo import LocalFrame
from gnss_ins.io.output import write_text_file
from gnss_ins.io.trajectory import read_trajectory_csv
from gnss_ins.series import Trajectory

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

    from gnss_ins.io.writer import BagMessages, BagTopic

FloatArray = NDArray[np.float64]

FORMATS = ("tum", "kitti", "kml", "gpx", "geojson", "bag", "mcap")
"""Every format ``gnss-ins export`` writes."""

DEFAULT_NAMES = {
    "tum": "trajectory.tum",
    "kitti": "trajectory.kitti",
    "kml": "trajectory.kml",
    "gpx": "trajectory.gpx",
    "geojson": "trajectory.geojson",
    "bag": "trajectory.bag",
    "mcap": "trajectory_mcap",
}
"""The output's name in the run folder when no ``-o`` is given."""

DEFAULT_EXPORTS = (DEFAULT_NAMES["tum"], DEFAULT_NAMES["kml"])
"""What every run folder gets when it is written (:func:`write_default_exports`)."""

ODOM_FRAME_ID = "map"
"""The odometry's fixed frame: the run's local ENU frame (REP 105's map, REP 103's axes)."""

# KML colours are aabbggrr; the same hues as the report's figures.
_KML_COLORS = {"smoother": "ffb4781f", "baseline": "ff0e7fff", "truth": "ff2ca02c"}
_KML_OTHER = "ffbd6794"
_KML_WIDTH = {"smoother": 3, "baseline": 2, "truth": 2}
_COVARIANCE_TYPE_UNKNOWN = 0
_COVARIANCE_TYPE_DIAGONAL_KNOWN = 2


@dataclass(frozen=True)
class Track:
    """One trajectory of a run: its name, rows, and σ columns (``sigma_*``) by name."""

    name: str
    trajectory: Trajectory
    sigma: dict[str, FloatArray] = field(default_factory=dict)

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


@dataclass(frozen=True)
class Exported:
    """What an export wrote, and what a user should know about it."""

    paths: list[Path]
    notes: list[str]


def _read_summary(folder: Path) -> dict[str, Any]:
    path = folder / "summary.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(
            f"{folder}: not a run folder (no summary.json); give the folder that "
            "`gnss-ins smooth` or `gnss-ins baseline` wrote"
        ) from None
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror})") from None
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON ({err}); rerun the estimator") from None
    if not isinstance(data, dict) or not isinstance(data.get("origin"), dict):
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
    track = Track(str(summary.get("estimator", folder.name)), traj, sigma)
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
    return Run(folder, frame, tracks, windows, notes)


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


# --- text formats --------------------------------------------------------------------------


def _stamp_s(stamp_ns: int) -> str:
    sec, ns = divmod(int(stamp_ns), NS_PER_S)
    return f"{sec}.{ns:09d}"


def tum_text(track: Track, frame: LocalFrame) -> str:
    """The track as a TUM trajectory in ``frame`` (module docstring), with a header comment."""
    p = track.enu_m(frame)
    q = quat_xyzw_from_matrix(track.enu_R_flu())
    lines = [
        f"# gnss-ins {track.name}: the IMU in local ENU at origin lat {frame.lat_deg:.9f} "
        f"lon {frame.lon_deg:.9f} alt {frame.alt_m:.3f} m; quaternion of body FLU in ENU",
        "# timestamp x y z qx qy qz qw",
    ]
    sec, ns = np.divmod(track.trajectory.stamp_ns, NS_PER_S)  # the stamp as _stamp_s has it
    row = "%d.%09d %.4f %.4f %.4f %.9f %.9f %.9f %.9f"  # one % per row: 10x faster
    cols = np.column_stack([p[:, :3], q]).tolist()
    lines += [row % (s, n, *c) for s, n, c in zip(sec.tolist(), ns.tolist(), cols, strict=True)]
    return "\n".join(lines) + "\n"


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
    return [str(x) for x in text]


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

    kml = simplekml.Kml(name=f"gnss-ins: {run.folder.name}")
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
        t = tr.trajectory
        track = folder.newgxtrack(name=f"{tr.name} trajectory")
        track.altitudemode = simplekml.AltitudeMode.clamptoground
        track.style = style
        track.newwhen(_iso_all(t.stamp_ns))
        track.newgxcoord(
            list(
                zip(
                    np.round(t.lon_deg, 9).tolist(),
                    np.round(t.lat_deg, 9).tolist(),
                    np.round(t.alt_m, 3).tolist(),
                    strict=True,
                )
            )
        )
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
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + out + "\n"


def gpx_text(run: Run, tracks: list[Track]) -> str:
    """The tracks as one GPX 1.1 document (module docstring)."""
    import gpxpy.gpx  # only the GPX export needs it

    gpx = gpxpy.gpx.GPX()
    gpx.name = f"gnss-ins: {run.folder.name}"
    gpx.creator = "gnss-ins"
    for name, text, a, _ in _markers(run):
        lon, lat, alt = _position_at(tracks[0], a)
        gpx.waypoints.append(
            gpxpy.gpx.GPXWaypoint(
                lat, lon, elevation=round(alt, 3), time=_datetime(a), name=name, description=text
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


def geojson_data(run: Run, tracks: list[Track]) -> dict[str, Any]:
    """The tracks as a GeoJSON FeatureCollection (RFC 7946; module docstring)."""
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
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(cos)
    vee = np.stack(
        [rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]],
        axis=1,
    )
    scale = np.where(th < 1e-8, 0.5, th / (2.0 * np.sin(np.maximum(th, 1e-8))))
    dt = np.diff(stamp_ns).astype(np.float64) / NS_PER_S
    w = vee * (scale / dt)[:, None]  # the rate over each gap between rows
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
        status = ty["sensor_msgs/msg/NavSatStatus"](status=0, service=1)  # a fix, GPS
        for k, stamp in enumerate(t.stamp_ns.tolist()):
            yield (
                stamp,
                ty["sensor_msgs/msg/NavSatFix"](
                    header=msgs.header(stamp, IMU_FRAME_ID, k),
                    status=status,
                    latitude=float(t.lat_deg[k]),
                    longitude=float(t.lon_deg[k]),
                    altitude=float(t.alt_m[k]),
                    position_covariance=fix_cov[k],
                    position_covariance_type=fix_type,
                ),
            )

    return [
        BagTopic(f"/{track.name}/odometry", "nav_msgs/msg/Odometry", odometry()),
        BagTopic(f"/{track.name}/fix", "sensor_msgs/msg/NavSatFix", navsat()),
    ]


def write_odometry_bag(
    run: Run, tracks: list[Track], path: Path, fmt: str, *, overwrite: bool = False
) -> None:
    """The tracks as a ROS1 bag (``fmt`` "bag") or a ROS2 mcap bag folder ("mcap")."""
    from gnss_ins.io.writer import write_topics

    def topics(msgs: BagMessages) -> list[BagTopic]:
        return [topic for tr in tracks for topic in _track_topics(run, tr, msgs)]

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


def export_run(
    folder: Path,
    fmt: str,
    output: Path | None = None,
    *,
    truth: Trajectory | None = None,
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Exported:
    """``gnss-ins export``: write the run folder's tracks in ``fmt`` (module docstring).

    Args:
        folder: the run folder.
        fmt: one of :data:`FORMATS`.
        output: the file (a bag folder for ``mcap``); default: :data:`DEFAULT_NAMES` in
            ``folder``.
        truth: a simulated drive's truth (``gnss_ins.eval.run.load_truth``): also exported,
            at the run's stamps and in its frame (TUM / KITTI: to :func:`truth_path`).
        overwrite: replace existing outputs.
        progress: receives a line per stage.

    Raises:
        ConfigError: an unknown format. InputError: the run folder cannot be read, or the
        truth does not overlap it. OutputError: an output exists (and not ``overwrite``)
        or its folder is missing.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; expected one of {', '.join(FORMATS)}")
    say = progress or (lambda _line: None)
    run = read_run(folder)
    say(f"read {folder}: " + ", ".join(f"{t.name} ({len(t.trajectory)} rows)" for t in run.tracks))
    out = output if output is not None else run.folder / DEFAULT_NAMES[fmt]
    say(f"writing {fmt} to {out}")
    return _export(run, fmt, out, truth, overwrite)


def _export(
    run: Run, fmt: str, output: Path | None, truth: Trajectory | None, overwrite: bool
) -> Exported:
    out = output if output is not None else run.folder / DEFAULT_NAMES[fmt]
    notes = list(run.notes)
    tracks = list(run.tracks)
    truth_tr: Track | None = None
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
        own = run.tracks[0]
        text_of: Callable[[Track, LocalFrame], str] = tum_text if fmt == "tum" else kitti_text
        if truth_tr is not None:
            _check_output(truth_path(out), overwrite)
            if fmt == "kitti":  # no stamps: keep the rows both have, line for line
                keep = np.isin(own.trajectory.stamp_ns, truth_tr.trajectory.stamp_ns)
                own = _rows(own, keep)
        paths.append(_write_text(out, text_of(own, run.frame), overwrite))
        if truth_tr is not None:
            paths.append(_write_text(truth_path(out), text_of(truth_tr, run.frame), overwrite))
        if len(run.tracks) > 1:
            notes.append(
                f"{fmt} holds one trajectory: the {own.name}'s (the baseline's is not in it)"
            )
    elif fmt == "kml":
        paths.append(_write_text(out, kml_text(run, tracks), overwrite))
    elif fmt == "gpx":
        paths.append(_write_text(out, gpx_text(run, tracks), overwrite))
    elif fmt == "geojson":
        text = json.dumps(geojson_data(run, tracks), allow_nan=False, separators=(",", ":"))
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
    """Write :data:`DEFAULT_EXPORTS` (TUM and KML) into a run folder that has its
    ``trajectory.csv`` and ``summary.json``; returns their paths."""
    run = read_run(folder)
    paths: list[Path] = []
    for fmt in ("tum", "kml"):
        paths += _export(run, fmt, None, None, True).paths
    return paths
