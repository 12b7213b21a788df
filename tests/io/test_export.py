"""``gnss-ins export``: evo, KML, GPX, GeoJSON, bag and mcap from one simulated run folder."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from gnss_ins.cli import main
from gnss_ins.conventions import NS_PER_S, enu_R_flu_from_vn_ypr, quat_xyzw_from_matrix
from gnss_ins.errors import InputError, OutputError
from gnss_ins.eval.run import load_truth, run_eval
from gnss_ins.io.export import export_run, read_run, truth_path
from gnss_ins.io.trajectory import read_trajectory_csv
from gnss_ins.series import Trajectory
from gnss_ins.sim.run import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother.run import run_smooth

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
def run(tmp_path_factory: pytest.TempPathFactory) -> RunFolder:
    """A smoothed city drive with its baseline, a GPS outage and a truth."""
    tmp = tmp_path_factory.mktemp("export")
    write_simulation(simulate(resolve_sim_config("circles", duration_s=150.0, seed=1)), tmp / "cal")
    write_simulation(simulate(resolve_sim_config("city", duration_s=150.0, seed=1)), tmp / "sim")
    out = tmp / "run"
    run_smooth(
        [tmp / "sim" / "drive.bag"],
        out,
        calib_from=[tmp / "cal" / "drive.bag"],
        outages=[OUTAGE],
        truth=tmp / "sim" / "truth.csv",
    )
    s = json.loads((out / "summary.json").read_text())
    o = s["origin"]
    smoother, sigma = read_trajectory_csv(
        out / "trajectory.csv", (o["lat_deg"], o["lon_deg"], o["alt_m"])
    )
    bo = json.loads((out / "baseline" / "summary.json").read_text())["origin"]
    baseline, _ = read_trajectory_csv(
        out / "baseline" / "trajectory.csv", (bo["lat_deg"], bo["lon_deg"], bo["alt_m"])
    )
    return RunFolder(
        out, tmp / "sim" / "truth.csv", smoother, sigma, baseline, s["first_message_ns"]
    )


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

    folder = run.folder if which == "smoother" else run.folder / "baseline"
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


def test_tum_stamps_frame_and_quaternions(run: RunFolder) -> None:
    rows = np.array(_tum(run.folder / "trajectory.tum"))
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
    assert names == ["start", "end", "GPS outage 1"]
    parsed = gpxpy.parse(out.read_text())  # and the library reads it back
    assert [len(t.segments[0].points) for t in parsed.tracks] == [
        len(run.smoother),
        len(run.baseline),
    ]


def test_geojson_is_strict_rfc7946_longitude_first(run: RunFolder, tmp_path: Path) -> None:
    out = tmp_path / "t.geojson"
    export_run(run.folder, "geojson", out)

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
    }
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
    for folder in (run.folder, run.folder / "baseline"):
        assert (folder / "trajectory.tum").is_file() and (folder / "trajectory.kml").is_file()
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
    assert small.notes == [f"{tmp_path / 'trajectory.csv'}: 1 row with a non-finite value left out"]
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
    assert "the baseline's is not in it" in cap.out
    assert "smoother (1499 rows), baseline (1501 rows)" in cap.err  # progress, on stderr
    again = ["export", str(run.folder), "--format", "tum", "-o", str(out), "--quiet"]
    assert main(again) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists already" in err[0] and "--overwrite" in err[0]
    assert main(["export", str(tmp_path / "none"), "--format", "kml", "--quiet"]) == 2
    assert "no such run folder" in capsys.readouterr().err
    assert main([*again, "--overwrite"]) == 0 and capsys.readouterr().err == ""
