"""``gnss-ins export``: evo, KML, GPX, GeoJSON, bag and mcap from one simulated run folder."""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from gnss_ins.cli import main
from gnss_ins.conventions import (
    NS_PER_S,
    enu_R_flu_from_vn_ypr,
    quat_xyzw_from_matrix,
    vn_ypr_from_enu_R_flu,
)
from gnss_ins.errors import ConfigError, InputError, OutputError
from gnss_ins.geo import LocalFrame
from gnss_ins.io.export import Mount, Track, export_run, frame_track, read_run, truth_path
from gnss_ins.io.trajectory import load_truth, read_trajectory_csv
from gnss_ins.runs.eval import run_eval
from gnss_ins.series import Trajectory
from tests.drives import CITY_RUN_OUTAGE, Drives

KML = {"kml": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}
GPX = {"gpx": "http://www.topografix.com/GPX/1/1"}
OUTAGE = (60.0, 20.0)


@dataclass(frozen=True)
class RunFolder:
    folder: Path
    truth_csv: Path
    smoother: Trajectory
    smoother_sigma: dict[str, np.ndarray]
    baseline: Trajectory
    first_message_ns: int


@pytest.fixture(scope="module")
def run(drives: Drives, city_run: Path) -> RunFolder:
    """A smoothed city drive with its baseline, a GPS outage and a truth (the session's
    ``city_run``: read only)."""
    assert OUTAGE == CITY_RUN_OUTAGE
    sim = drives.folder("city", 150.0)
    out = city_run
    s = json.loads((out / "summary.json").read_text())
    o = s["origin"]
    smoother, sigma = read_trajectory_csv(
        out / "trajectory.csv", (o["lat_deg"], o["lon_deg"], o["alt_m"])
    )
    bo = json.loads((out / "baseline" / "summary.json").read_text())["origin"]
    baseline, _ = read_trajectory_csv(
        out / "baseline" / "trajectory.csv", (bo["lat_deg"], bo["lon_deg"], bo["alt_m"])
    )
    return RunFolder(out, sim / "truth.csv", smoother, sigma, baseline, s["first_message_ns"])


def _stamp_ns(iso: str) -> int:
    """Integer ns of an ISO 8601 UTC stamp with up to 9 decimals (``...Z``)."""
    base, _, frac = iso.rstrip("Z").partition(".")
    sec = int(datetime.fromisoformat(base + "+00:00").timestamp())
    return sec * NS_PER_S + int((frac or "0").ljust(9, "0"))


def _tum(path: Path) -> list[list[str]]:
    """The rows of a TUM file (comment lines left out), as text fields."""
    return [ln.split() for ln in path.read_text().splitlines() if not ln.startswith("#")]


def _yaw_deg(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q.T
    return np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


# --- evo -----------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["smoother", "baseline"])
def test_evo_ape_against_the_truth_export_gives_the_eval_rmse(
    run: RunFolder, tmp_path: Path, which: str
) -> None:
    from evo.core.metrics import PoseRelation
    from evo.core.sync import associate_trajectories
    from evo.core.trajectory import Plane
    from evo.main_ape import ape
    from evo.tools.file_interface import read_tum_trajectory_file

    own = tmp_path / "run"  # run_eval writes eval.json: into a copy of the shared folder
    shutil.copytree(run.folder, own)
    folder = own if which == "smoother" else own / "baseline"
    out = tmp_path / "est.tum"
    res = export_run(folder, "tum", out, truth=load_truth(run.truth_csv)[0])
    assert res.paths == [out, truth_path(out)] == [out, tmp_path / "est_truth.tum"]
    run_eval(folder, run.truth_csv, overwrite=True)  # what `gnss-ins eval` writes
    ev = json.loads((folder / "eval.json").read_text())
    h, v = ev["horizontal"]["rmse_m"], ev["vertical"]["rmse_m"]
    assert h > 0.3  # a real error to reproduce, not a trivial zero

    def evo_rmse(plane: Plane | None) -> tuple[float, int]:
        ref = read_tum_trajectory_file(str(truth_path(out)))
        est = read_tum_trajectory_file(str(out))
        ref, est = associate_trajectories(ref, est, max_diff=1e-3)
        result = ape(ref, est, PoseRelation.translation_part, project_to_plane=plane)
        return float(result.stats["rmse"]), est.num_poses

    rmse_xy, n = evo_rmse(Plane.XY)
    assert n == ev["horizontal"]["n"]
    assert rmse_xy == pytest.approx(h, abs=1e-3)  # measured 6 µm
    rmse_3d, _ = evo_rmse(None)
    assert rmse_3d == pytest.approx(np.hypot(h, v), abs=1e-3)


def test_evo_associates_the_two_estimators_pose_for_pose(run: RunFolder) -> None:
    """evo_ape on the two estimators' default TUM files, with evo's default --t_max_diff
    (10 ms), matches every pose (both on the --rate grid) and gives the horizontal
    difference of their trajectory.csv rows at the same stamps; the files' names tell them
    apart in evo's legend."""
    import subprocess
    import sys

    from evo.tools.file_interface import read_tum_trajectory_file

    sm, bl = run.folder / "smoother.tum", run.folder / "baseline" / "baseline.tum"
    evo_ape = Path(sys.executable).with_name("evo_ape")
    cmd = [str(evo_ape), "tum", str(bl), str(sm), "-v", "--project_to_plane", "xy"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    found = re.search(r"Found (\d+) of max\. (\d+) possible matching", out)
    assert found is not None, out
    matched, possible = int(found[1]), int(found[2])
    n_sm = read_tum_trajectory_file(str(sm)).num_poses
    n_bl = read_tum_trajectory_file(str(bl)).num_poses
    assert possible == min(n_sm, n_bl) and matched / max(n_sm, n_bl) >= 0.99  # measured 100 %
    rmse = float(re.search(r"rmse\s+([0-9.]+)", out)[1])  # type: ignore[index]
    common, i, j = np.intersect1d(run.smoother.stamp_ns, run.baseline.stamp_ns, return_indices=True)
    assert common.size == matched
    d = run.smoother.enu_m[i, :2] - run.baseline.enu_m[j, :2]
    assert rmse == pytest.approx(np.sqrt(np.mean(np.sum(d**2, axis=1))), abs=1e-4)
    assert read_tum_trajectory_file(str(sm)).name != read_tum_trajectory_file(str(bl)).name


def test_the_fixes_are_a_reference_for_evo(run: RunFolder, tmp_path: Path) -> None:
    """gnss_fixes.tum: every fix with a position, at its receive stamp − the estimated
    latency; evo_ape against the estimate's antenna (associated within half a grid step)
    gives the fixes' error: about a metre at the used fixes, tens of metres at the cold
    start's fixes the smoother left out."""
    from evo.core.metrics import PoseRelation
    from evo.core.sync import associate_trajectories
    from evo.main_ape import ape
    from evo.tools.file_interface import read_tum_trajectory_file

    summary = json.loads((run.folder / "summary.json").read_text())
    rows = np.array(_tum(run.folder / "gnss_fixes.tum"))
    table = (run.folder / "gnss_fixes.csv").read_text().splitlines()
    assert table[0] == "stamp_ns,valid_ns,lat_deg,lon_deg,alt_m,fix_quality,status"
    fields = [ln.split(",") for ln in table[1:]]
    status = [f[6] for f in fields]
    assert status.count("withheld") > 10 and status.count("used") > 100
    lag = np.array([int(f[0]) - int(f[1]) for f in fields])
    assert np.all(lag == round(summary["gnss_latency_s"] * NS_PER_S))
    stamps = [int(a) * NS_PER_S + int(b) for a, b in (r.split(".") for r in rows[:, 0])]
    assert stamps == sorted(int(f[1]) for f in fields if f[6] != "unusable")
    assert np.all(rows[:, 4:8].astype(float) == [0, 0, 0, 1])
    antenna = tmp_path / "smoother_antenna.tum"
    export_run(run.folder, "tum", antenna, frame_id="antenna")
    ref = read_tum_trajectory_file(str(run.folder / "gnss_fixes.tum"))
    est = read_tum_trajectory_file(str(antenna))
    inside = (ref.timestamps >= est.timestamps[0]) & (ref.timestamps <= est.timestamps[-1])
    assert (~inside).sum() <= 1  # the first fix may be valid before the first IMU sample
    ref, est = associate_trajectories(ref, est, max_diff=0.05)
    assert ref.num_poses == inside.sum()
    from evo.core.trajectory import Plane

    result = ape(ref, est, PoseRelation.translation_part, project_to_plane=Plane.XY)
    err = result.np_arrays["error_array"]
    order = sorted((int(f[1]), f[6]) for f in fields if f[6] != "unusable")
    valid_s = np.array([v for v, _ in order]) / NS_PER_S
    k = np.abs(ref.timestamps[:, None] - valid_s[None, :]).argmin(axis=1)  # float seconds
    kind = np.array([order[i][1] for i in k])
    used = kind == "used"
    assert used.sum() > 100
    # The used fixes' error is the simulated GNSS noise; the rejected ones are the cold start.
    rms_used = float(np.sqrt(np.mean(err[used] ** 2)))
    assert 0.5 < rms_used < 1.5  # measured 0.99 m
    assert np.all(err[kind == "rejected"] > 10.0)
    with pytest.raises(ConfigError, match="TUM reference"):
        export_run(run.folder, "kml", tmp_path / "x.kml", fixes=True)


def test_base_link_is_the_cars_frame(run: RunFolder, tmp_path: Path) -> None:
    """smoother_base_link.tum: the rear-axle centre moves along the car's heading (no
    lateral slip: the non-holonomic constraint holds there), and sits x_c behind the IMU."""
    summary = json.loads((run.folder / "summary.json").read_text())
    rows = np.array(_tum(run.folder / "smoother_base_link.tum")).astype(float)
    imu = np.array(_tum(run.folder / "smoother.tum")).astype(float)
    assert np.array_equal(rows[:, 0], imu[:, 0])
    d = np.linalg.norm(rows[:, 1:3] - imu[:, 1:3], axis=1)
    assert np.allclose(d, summary["x_c_m"], atol=0.01 * summary["x_c_m"] + 2e-4)
    t = rows[:, 0]
    vel = np.gradient(rows[:, 1:3], t, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > 3.0
    yaw = np.radians(_yaw_deg(rows[:, 4:8]))
    lateral = -np.sin(yaw) * vel[:, 0] + np.cos(yaw) * vel[:, 1]
    imu_yaw = np.radians(_yaw_deg(imu[:, 4:8]))
    imu_vel = np.gradient(imu[:, 1:3], t, axis=0)
    imu_lateral = -np.sin(imu_yaw) * imu_vel[:, 0] + np.cos(imu_yaw) * imu_vel[:, 1]
    rms = float(np.sqrt(np.mean(lateral[moving] ** 2)))
    assert rms < 0.05  # measured 0.01 m/s
    assert float(np.sqrt(np.mean(imu_lateral[moving] ** 2))) > 4 * rms
    dyaw = np.degrees(np.angle(np.exp(1j * (yaw - imu_yaw))))
    assert np.allclose(dyaw, summary["imu_mounting_yaw_deg"], atol=1e-3)


def test_base_link_of_an_imu_turned_in_the_car() -> None:
    """A car driving due east with its IMU turned 7° counter-clockwise (mounting yaw −7°,
    drive1's sign) and 2° nose-up, x_c 1.2 m: base_link heads east, level, 1.2 m west of
    the IMU; the antenna frame is the IMU's attitude at the lever arm."""
    n = 5
    stamps = np.arange(n, dtype=np.int64) * NS_PER_S
    mount = Mount(1.2, -7.0, 2.0, (0.5, 0.1, 0.8))
    imu_R = np.tile(mount.car_R_imu(), (n, 1, 1))  # enu_R_imu = car_R_imu: the car faces east
    yaw, pitch, roll = vn_ypr_from_enu_R_flu(imu_R)
    heading = np.mod(yaw, 360.0)
    assert np.allclose(heading, 83.0, atol=0.1)  # the IMU's x axis 7° left of east
    assert np.allclose(pitch, 2.0, atol=0.3)  # and nose-up
    p = np.column_stack([10.0 * np.arange(n), np.zeros(n), np.zeros(n)])
    vel = np.tile([10.0, 0.0, 0.0], (n, 1))
    traj = Trajectory(
        stamps, p, *LocalFrame(42.0, -71.0, 0.0).to_geodetic(p), vel, heading,
        pitch, roll, (42.0, -71.0, 0.0),
    )  # fmt: skip
    track = Track("smoother", traj, {}, mount)
    base = frame_track(track, "base_link").trajectory
    assert np.allclose(base.heading_deg, 90.0) and np.allclose(base.pitch_deg, 0.0, atol=1e-9)
    assert np.allclose(base.roll_deg, 0.0, atol=1e-9)
    assert np.allclose(base.enu_m - p, [-1.2, 0.0, 0.0], atol=1e-9)
    assert np.allclose(base.vel_enu_mps, vel)
    ant = frame_track(track, "antenna").trajectory
    assert np.allclose(ant.enu_m - p, imu_R[0] @ [0.5, 0.1, 0.8])
    assert np.allclose(ant.heading_deg, heading)


def test_tum_stamps_frame_and_quaternions(run: RunFolder) -> None:
    rows = np.array(_tum(run.folder / "smoother.tum"))
    t = run.smoother
    stamps = [int(a) * NS_PER_S + int(b) for a, b in (s.split(".") for s in rows[:, 0])]
    assert stamps == t.stamp_ns.tolist()
    assert np.array_equal(rows[:, 1:4].astype(float), np.round(t.enu_m, 4))
    q = quat_xyzw_from_matrix(enu_R_flu_from_vn_ypr(t.heading_deg, t.pitch_deg, t.roll_deg))
    assert np.allclose(rows[:, 4:8].astype(float), q, atol=1e-9)


def test_kitti_with_a_truth_keeps_the_rows_both_have(run: RunFolder, tmp_path: Path) -> None:
    truth = load_truth(run.truth_csv)[0]
    export_run(run.folder, "kitti", tmp_path / "est.kitti", truth=truth)
    export_run(run.folder, "tum", tmp_path / "est.tum", truth=truth)
    for kitti, tum_path in (
        (tmp_path / "est.kitti", tmp_path / "est.tum"),
        (tmp_path / "est_truth.kitti", tmp_path / "est_truth.tum"),
    ):
        poses = np.loadtxt(kitti).reshape(-1, 3, 4)
        tum = np.array(_tum(tum_path), dtype=float)
        assert len(poses) == len(tum) > 1000  # the truth covers the whole run here
        assert np.abs(poses[:, :, 3] - tum[:, 1:4]).max() <= 5.01e-5  # TUM: 0.1 mm
        rot = poses[:, :, :3]
        assert np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max() < 1e-8
        assert np.abs(_yaw_deg(quat_xyzw_from_matrix(rot)) - _yaw_deg(tum[:, 4:8])).max() < 1e-5


# --- frames --------------------------------------------------------------------------------


def test_due_east_is_tum_yaw_zero_and_a_kml_track_of_rising_longitude(
    run: RunFolder, tmp_path: Path
) -> None:
    truth, _ = load_truth(run.truth_csv)
    out = tmp_path / "est.tum"
    export_run(run.folder, "tum", out, truth=truth)
    ref = np.array(_tum(truth_path(out)), dtype=float)
    est = np.array(_tum(out), dtype=float)
    # The city drive leaves due east: the truth's rows there, and the estimate's.
    tt, head = ref[:, 0], np.interp(ref[:, 0], truth.stamp_ns / 1e9, truth.heading_deg)
    speed = np.interp(tt, truth.stamp_ns / 1e9, np.hypot(*truth.vel_enu_mps[:, :2].T))
    east = (np.abs(head - 90.0) < 1e-6) & (speed > 2.0)
    east &= np.cumsum(np.diff(east.astype(int), prepend=0) == 1) == 1  # the first stretch
    assert east.sum() > 30
    assert np.abs(_yaw_deg(ref[east, 4:8])).max() < 1e-3
    e_est = np.isin(est[:, 0], tt[east])
    assert np.abs(_yaw_deg(est[e_est, 4:8])).max() < 2.0  # the smoother's heading error
    assert np.all(np.diff(ref[east, 1]) > 0) and np.ptp(ref[east, 2]) < 0.01  # x is east
    # KML: along those rows the longitude increases, the latitude stays.
    kml = tmp_path / "t.kml"
    export_run(run.folder, "kml", kml, truth=truth)
    tracks = {
        pm.findtext("kml:name", namespaces=KML): pm
        for pm in ET.parse(kml).getroot().iterfind(".//kml:Placemark", KML)
    }
    track = tracks["truth trajectory"].find("gx:Track", KML)
    assert track is not None
    when = np.array([_stamp_ns(w.text or "") for w in track.iterfind("kml:when", KML)])
    coord = np.array([(c.text or "").split() for c in track.iterfind("gx:coord", KML)], float)
    assert len(when) == len(coord) == len(ref)  # the truth's rows, as in its TUM file
    assert np.all(np.abs(when - ref[:, 0] * 1e9) < 1e6)
    assert np.all(np.diff(coord[east, 0]) > 0) and np.ptp(coord[east, 1]) < 1e-7


# --- KML, GPX, GeoJSON ---------------------------------------------------------------------


def test_kml_parses_with_namespaces_and_round_trips(run: RunFolder) -> None:
    """The default trajectory.kml: smoother and baseline, each a gx:Track in its own style,
    and placemarks at the start, the end and the outage."""
    root = ET.parse(run.folder / "trajectory.kml").getroot()
    assert root.tag == f"{{{KML['kml']}}}kml"
    # the run's name, not the staging folder's it was written in (.NAME.XXXX.partial)
    assert root.findtext("kml:Document/kml:name", namespaces=KML) == f"gnss-ins: {run.folder.name}"
    marks = {}
    styles = {}
    for pm in root.iterfind(".//kml:Placemark", KML):
        name = pm.findtext("kml:name", namespaces=KML)
        marks[name] = pm
        styles[name] = pm.findtext("kml:styleUrl", namespaces=KML)
    assert {"smoother trajectory", "baseline trajectory", "start", "end", "GPS outage 1"} <= set(
        marks
    )
    assert styles["smoother trajectory"] != styles["baseline trajectory"]
    for name, traj in (("smoother", run.smoother), ("baseline", run.baseline)):
        track = marks[f"{name} trajectory"].find("gx:Track", KML)
        assert track is not None
        when = [_stamp_ns(w.text or "") for w in track.iterfind("kml:when", KML)]
        coord = np.array([(c.text or "").split() for c in track.iterfind("gx:coord", KML)], float)
        assert len(when) == len(coord) == len(traj)
        assert np.array_equal(np.array(when), traj.stamp_ns // 1_000_000 * 1_000_000)
        assert np.abs(coord[:, 0] - traj.lon_deg).max() < 1e-7
        assert np.abs(coord[:, 1] - traj.lat_deg).max() < 1e-7
        assert np.abs(coord[:, 2] - traj.alt_m).max() < 1e-3
    span = marks["GPS outage 1"].find("kml:TimeSpan", KML)
    assert span is not None
    begin = _stamp_ns(span.findtext("kml:begin", namespaces=KML) or "")
    end = _stamp_ns(span.findtext("kml:end", namespaces=KML) or "")
    assert begin == run.first_message_ns + int(OUTAGE[0] * NS_PER_S)
    assert end - begin == int(OUTAGE[1] * NS_PER_S)
    start = marks["start"].findtext("kml:Point/kml:coordinates", namespaces=KML) or ""
    lon, lat, _ = (float(x) for x in start.split(","))
    assert (lon, lat) == pytest.approx((run.smoother.lon_deg[0], run.smoother.lat_deg[0]), abs=1e-9)


def test_gpx_parses_with_its_namespace_and_round_trips(run: RunFolder, tmp_path: Path) -> None:
    import gpxpy

    out = tmp_path / "t.gpx"
    export_run(run.folder, "gpx", out)
    root = ET.parse(out).getroot()
    assert root.tag == f"{{{GPX['gpx']}}}gpx" and root.get("version") == "1.1"
    trks = {t.findtext("gpx:name", namespaces=GPX): t for t in root.iterfind("gpx:trk", GPX)}
    assert set(trks) == {"smoother", "baseline"}
    for name, traj in (("smoother", run.smoother), ("baseline", run.baseline)):
        pts = trks[name].findall("gpx:trkseg/gpx:trkpt", GPX)
        assert len(pts) == len(traj)
        lat = np.array([float(p.get("lat", "nan")) for p in pts])
        lon = np.array([float(p.get("lon", "nan")) for p in pts])
        assert np.abs(lat - traj.lat_deg).max() < 1e-7 and np.abs(lon - traj.lon_deg).max() < 1e-7
        times = np.array([_stamp_ns(p.findtext("gpx:time", namespaces=GPX) or "") for p in pts])
        assert np.abs(times - traj.stamp_ns).max() < 1000  # microseconds in GPX
    names = [w.findtext("gpx:name", namespaces=GPX) for w in root.iterfind("gpx:wpt", GPX)]
    assert names[:3] == ["start", "end", "GPS outage 1"]
    # The fixes: a waypoint each, at its time of validity, typed by its status.
    fixes = [w for w in root.iterfind("gpx:wpt", GPX) if w.findtext("gpx:type", namespaces=GPX)]
    ref = _tum(run.folder / "gnss_fixes.tum")
    assert len(fixes) == len(names) - 3 == len(ref)
    t_fix = np.array([_stamp_ns(w.findtext("gpx:time", namespaces=GPX) or "") for w in fixes])
    t_ref = np.array([int(a) * NS_PER_S + int(b) for a, b in (r[0].split(".") for r in ref)])
    assert np.abs(t_fix - t_ref).max() < 1000
    kinds = {w.findtext("gpx:type", namespaces=GPX) for w in fixes}
    assert kinds == {"gnss_fixes: used", "gnss_fixes: withheld", "gnss_fixes: rejected"}
    parsed = gpxpy.parse(out.read_text())  # and the library reads it back
    assert [len(t.segments[0].points) for t in parsed.tracks] == [
        len(run.smoother),
        len(run.baseline),
    ]


def test_geojson_is_strict_rfc7946_longitude_first(run: RunFolder, tmp_path: Path) -> None:
    small = tmp_path / "lines.geojson"
    export_run(run.folder, "geojson", small)
    kinds = [f["geometry"]["type"] for f in json.loads(small.read_text())["features"]]
    assert kinds.count("LineString") == 2  # by default a line per estimator, no row points
    out = tmp_path / "t.geojson"
    export_run(run.folder, "geojson", out, points=True)
    assert small.stat().st_size < 0.3 * out.stat().st_size

    def no_constants(name: str) -> None:
        raise AssertionError(f"not strict JSON: {name}")

    data = json.loads(out.read_text(), parse_constant=no_constants)
    assert data["type"] == "FeatureCollection" and "crs" not in data  # RFC 7946: WGS-84 only
    lines = [f for f in data["features"] if f["geometry"]["type"] == "LineString"]
    assert [f["properties"]["track"] for f in lines] == ["smoother", "baseline"]
    c = np.array(lines[0]["geometry"]["coordinates"])
    t = run.smoother
    assert np.abs(c[:, 0] - t.lon_deg).max() < 1e-7 and np.abs(c[:, 1] - t.lat_deg).max() < 1e-7
    assert np.all(c[:, 0] < -70.0) and np.all(c[:, 1] > 42.0)  # Boston: longitude first
    points = [f for f in data["features"] if f["properties"].get("track") == "smoother"][1:]
    assert len(points) == len(t)
    p = points[100]["properties"]
    assert (
        p["stamp_ns"] == int(t.stamp_ns[100])
        and _stamp_ns(p["time"]) // 10**6 == p["stamp_ns"] // 10**6
    )
    assert p["heading_deg"] == pytest.approx(t.heading_deg[100], abs=1e-4)
    assert p["sigma_east_m"] == pytest.approx(run.smoother_sigma["sigma_east_m"][100], rel=1e-4)
    base = [f for f in data["features"] if f["properties"].get("track") == "baseline"][1:]
    assert "sigma_east_m" not in base[0]["properties"] and "heading_deg" in base[0]["properties"]
    fixes = [f for f in data["features"] if f["properties"].get("layer") == "gnss_fixes"]
    assert {f["properties"]["status"] for f in fixes} == {"used", "withheld", "rejected"}
    assert len(fixes) == len(_tum(run.folder / "gnss_fixes.tum"))
    markers = [f["properties"]["marker"] for f in data["features"] if "marker" in f["properties"]]
    assert markers == ["start", "end", "GPS outage 1"]


# --- bags ----------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["bag", "mcap"])
def test_bag_and_mcap_read_back_with_the_runs_poses_and_stamps(
    run: RunFolder, tmp_path: Path, fmt: str
) -> None:
    out = tmp_path / ("t.bag" if fmt == "bag" else "t_mcap")
    export_run(run.folder, fmt, out)
    got: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([out]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            got.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    assert types == {
        "/smoother/odometry": "nav_msgs/msg/Odometry",
        "/smoother/fix": "sensor_msgs/msg/NavSatFix",
        "/baseline/odometry": "nav_msgs/msg/Odometry",
        "/baseline/fix": "sensor_msgs/msg/NavSatFix",
        "/gnss/fix": "sensor_msgs/msg/NavSatFix",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
    }
    # /tf: map -> base_link per row (the base_link export's poses); /tf_static: base_link
    # -> imu_link x_c ahead, imu_link -> gnss_antenna at the lever arm.
    summary = json.loads((run.folder / "summary.json").read_text())
    tf = got["/tf"]
    base = np.array(_tum(run.folder / "smoother_base_link.tum")).astype(float)
    tr = [m.transforms[0] for _, m in tf]
    assert {(x.header.frame_id, x.child_frame_id) for x in tr} == {("map", "base_link")}
    xyz = np.array([[x.transform.translation.x, x.transform.translation.y] for x in tr])
    assert np.abs(xyz - base[:, 1:3]).max() < 1e-4
    ((_, static),) = got["/tf_static"]
    links = {(x.header.frame_id, x.child_frame_id): x.transform for x in static.transforms}
    imu = links["base_link", "imu_link"].translation
    assert (imu.x, imu.y, imu.z) == pytest.approx((summary["x_c_m"], 0.0, 0.0), abs=1e-9)
    arm = links["imu_link", "gnss_antenna"].translation
    assert [arm.x, arm.y, arm.z] == pytest.approx(summary["gnss_antenna_lever_arm_m"])
    gnss = got["/gnss/fix"]
    assert [s for s, _ in gnss] == [
        int(a) * NS_PER_S + int(b)
        for a, b in (r[0].split(".") for r in _tum(run.folder / "gnss_fixes.tum"))
    ]
    assert gnss[0][1].header.frame_id == "gnss_antenna"
    t = run.smoother
    odo = got["/smoother/odometry"]
    stamps = np.array([s for s, _ in odo])
    headers = np.array([m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for _, m in odo])
    assert np.array_equal(stamps, t.stamp_ns) and np.array_equal(headers, t.stamp_ns)
    pos = np.array(
        [[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, m in odo]
    )
    assert np.array_equal(pos, t.enu_m)
    quat = np.array(
        [
            [
                m.pose.pose.orientation.x,
                m.pose.pose.orientation.y,
                m.pose.pose.orientation.z,
                m.pose.pose.orientation.w,
            ]
            for _, m in odo
        ]
    )
    q = quat_xyzw_from_matrix(enu_R_flu_from_vn_ypr(t.heading_deg, t.pitch_deg, t.roll_deg))
    assert np.allclose(quat, q, atol=1e-12)
    m = odo[500][1]
    assert m.header.frame_id == "map" and m.child_frame_id == "imu_link"
    cov = np.array(m.pose.covariance).reshape(6, 6)
    s = {k: v[500] for k, v in run.smoother_sigma.items()}
    assert np.allclose(
        np.diag(cov),
        [
            s["sigma_east_m"] ** 2,
            s["sigma_north_m"] ** 2,
            s["sigma_up_m"] ** 2,
            0,
            0,
            np.radians(s["sigma_heading_deg"]) ** 2,
        ],
    )
    # The twist is in the body frame: forward speed on x.
    v_body = np.array([m.twist.twist.linear.x, m.twist.twist.linear.y])
    assert v_body[0] == pytest.approx(np.hypot(*t.vel_enu_mps[500, :2]), abs=0.05)
    assert abs(v_body[1]) < 0.3
    # ... and the body rate about z is the heading's rate of change (clockwise heading).
    w_z = np.array([m.twist.twist.angular.z for _, m in odo])
    yaw_rate = -np.gradient(np.unwrap(np.radians(t.heading_deg)), t.stamp_ns / 1e9)
    assert np.abs(w_z - yaw_rate).max() < 0.01 and np.abs(w_z).max() > 0.3  # turns
    fix = got["/smoother/fix"]
    assert np.array_equal(np.array([s for s, _ in fix]), t.stamp_ns)
    assert np.array_equal(np.array([f.latitude for _, f in fix]), t.lat_deg)
    assert fix[0][1].position_covariance_type == 2
    base_fix = got["/baseline/fix"]
    assert len(base_fix) == len(run.baseline) and base_fix[0][1].position_covariance_type == 0


# --- run folders, errors, the command ------------------------------------------------------


def test_every_run_folder_has_tum_and_kml(run: RunFolder) -> None:
    for folder, name in ((run.folder, "smoother"), (run.folder / "baseline", "baseline")):
        for f in (f"{name}.tum", f"{name}_base_link.tum", "gnss_fixes.tum", "trajectory.kml"):
            assert (folder / f).is_file(), f
    base = ET.parse(run.folder / "baseline" / "trajectory.kml").getroot()
    names = {n.text for n in base.iterfind(".//kml:Placemark/kml:name", KML)}
    assert "baseline trajectory" in names and "smoother trajectory" not in names


def test_bad_run_folders_and_existing_outputs(run: RunFolder, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such run folder"):
        read_run(tmp_path / "nowhere")
    with pytest.raises(InputError, match=r"no summary\.json"):
        read_run(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_run(tmp_path)
    (tmp_path / "summary.json").write_bytes(b"\xff\xfe{}")
    with pytest.raises(InputError, match="not a JSON text file"):
        read_run(tmp_path)
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="expected a JSON object"):
        read_run(tmp_path)
    (tmp_path / "summary.json").write_text('{"origin": {"lat_deg": 1, "lon_deg": 2, "alt_m": 0}}')
    with pytest.raises(InputError, match=r"no trajectory\.csv"):
        read_run(tmp_path)
    lines = (run.folder / "trajectory.csv").read_text().splitlines()[:11]
    fields = lines[5].split(",")
    fields[10] = "nan"  # a heading
    lines[5] = ",".join(fields)
    (tmp_path / "trajectory.csv").write_text("\n".join(lines) + "\n")
    small = read_run(tmp_path)
    assert len(small.tracks[0].trajectory) == 9
    assert small.notes == [
        f"{tmp_path / 'trajectory.csv'}: 1 row with a non-finite value left out",
        f"{tmp_path} has no gnss_fixes.csv (an older run folder): no GNSS fixes layer",
    ]
    with pytest.raises(InputError, match=r"no gnss_fixes\.csv; rerun"):
        export_run(tmp_path, "tum", fixes=True)
    (tmp_path / "summary.json").write_text(
        '{"origin": {"lat_deg": 1, "lon_deg": 2, "alt_m": 0}, "first_message_ns": 5, '
        '"gps_outages": [{"start": 3}]}'
    )
    with pytest.raises(InputError, match="gps_outages must be a list"):
        read_run(tmp_path)
    with pytest.raises(OutputError, match="exists already"):
        export_run(run.folder, "kml")  # the default trajectory.kml is there
    with pytest.raises(OutputError, match="folder does not exist"):
        export_run(run.folder, "gpx", tmp_path / "missing" / "t.gpx")
    assert not list(tmp_path.glob(".*partial"))


def test_export_command(run: RunFolder, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.tum"
    truth = ["--truth", str(run.truth_csv)]
    assert main(["export", str(run.folder), "--format", "tum", "-o", str(out), *truth]) == 0
    cap = capsys.readouterr()
    assert f"wrote {out}" in cap.out and f"wrote {tmp_path / 'x_truth.tum'}" in cap.out
    assert "the baseline's is its own folder's baseline.tum" in cap.out
    assert "smoother (1498 rows), baseline (1501 rows)" in cap.err  # progress, on stderr
    again = ["export", str(run.folder), "--format", "tum", "-o", str(out), "--quiet"]
    assert main(again) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists already" in err[0] and "--overwrite" in err[0]
    assert main(["export", str(tmp_path / "none"), "--format", "kml", "--quiet"]) == 2
    assert "no such run folder" in capsys.readouterr().err
    assert main([*again, "--overwrite"]) == 0 and capsys.readouterr().err == ""
    # --frame, --fixes and --points reach the export
    base = tmp_path / "car.tum"
    cmd = ["export", str(run.folder), "--format", "tum", "--quiet"]
    assert main([*cmd, "--frame", "base_link", "-o", str(base)]) == 0
    assert _tum(base) == _tum(run.folder / "smoother_base_link.tum")
    fixes = tmp_path / "fixes.tum"
    assert main([*cmd, "--fixes", "-o", str(fixes)]) == 0
    assert _tum(fixes) == _tum(run.folder / "gnss_fixes.tum")
    capsys.readouterr()
    assert main(["export", str(run.folder), "--format", "gpx", "--fixes", "--quiet"]) == 2
    assert "--fixes writes a TUM reference" in capsys.readouterr().err
    pts = tmp_path / "p.geojson"
    geo = ["export", str(run.folder), "--format", "geojson", "--points", "-o", str(pts)]
    assert main([*geo, "--quiet"]) == 0
    kinds = [f["geometry"]["type"] for f in json.loads(pts.read_text())["features"]]
    assert kinds.count("Point") > len(run.smoother)
