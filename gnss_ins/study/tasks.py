"""The study's task: one plain function of a :class:`~gnss_ins.study.spec.RunSpec`.

:func:`run_task` runs each estimator on the run's drive and returns one result row per
estimator (plain dicts of numbers and strings). It never raises for a failed run: the
error's class and message go into the row (``status = "failed"``) and the study goes on.

A drive read from files is kept in the worker process (:data:`CACHE_SIZE` drives), so
many runs on one drive read it once per worker; simulated drives are made per run (each
seed is its own drive). Both estimators are scored by the project's one metric for the
run's kind: the withheld fixes (:mod:`gnss_ins.eval.withheld`) when the run has outages on
a drive without truth, the truth (:mod:`gnss_ins.eval.metrics`) when the drive has one.
What the reader counted of the drive goes with every row: the messages or rows it left out
in all as the column ``read_dropped`` (:func:`gnss_ins.recording.reading_dropped`) and, for
a drive read from files, every count as ``reading``
(:func:`gnss_ins.recording.reading_summary`, made once per drive read), not a column: the
first run of each worker on a drive carries it back, in its first row only, and the study
writes it once per drive in ``reading.json``.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.errors import GnssInsError
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.eval.withheld import WithheldScore, score_trajectory, score_withheld
from gnss_ins.geo import LocalFrame
from gnss_ins.recording import Recording, reading_dropped, reading_summary
from gnss_ins.series import Trajectory
from gnss_ins.study.spec import DriveSpec, RunSpec, first_message_ns

if TYPE_CHECKING:  # gtsam is imported by the workers only when they smooth
    from gnss_ins.factors.problem import Problem
    from gnss_ins.smoother.solve import Solution

CACHE_SIZE = 2  # drives kept per worker process

OUTAGE_METRICS = (
    "withheld_median_m",
    "withheld_p95_m",
    "withheld_max_m",
    "withheld_n",
    "time_offset_s",
    "alignment_median_m",
    "withheld_nll",
    "prediction_median_m",
    "error_over_sigma_rms",
)
TRUTH_METRICS = (
    "horizontal_rmse_m",
    "horizontal_max_m",
    "relative_10s_rms_m",
    "heading_rmse_deg",
    "x_c_error_m",
    "gnss_latency_error_s",
    "antenna_arm_error_m",
    "hard_iron_error_fraction",
)
ESTIMATES = ("x_c_m", "gnss_latency_s")
MAIN_METRIC = {"outage": "withheld_median_m", "montecarlo": "horizontal_rmse_m"}


@dataclass
class Drive:
    """A drive as a worker holds it: the recording, its fixes in one frame, the truth."""

    rec: Recording
    first_ns: int
    frame: LocalFrame
    fix_stamp_ns: NDArray[np.int64]
    fix_enu_m: NDArray[np.float64]
    truth: Trajectory | None = None
    truth_params: dict[str, Any] | None = None
    self_calibration: list[MagCalibration] = field(default_factory=list)  # lazily, once
    reading: dict[str, Any] = field(default_factory=dict)  # reading_summary, made once
    reading_sent: bool = False  # a run of this worker has carried ``reading`` back

    def withheld(self, outages: tuple[tuple[float, float], ...]) -> NDArray[np.bool_]:
        """The fixes inside the outage windows (seconds from the first message)."""
        t = (self.fix_stamp_ns - self.first_ns) / 1e9
        out = np.zeros(len(t), dtype=bool)
        for start, length in outages:
            out |= (t >= start) & (t < start + length)
        return out


_CACHE: OrderedDict[DriveSpec, Drive] = OrderedDict()
_LOCK = threading.Lock()  # a Dask worker may run tasks in several threads


def _make_drive(rec: Recording, truth: Trajectory | None, params: dict[str, Any] | None) -> Drive:
    g = rec.gnss
    if g is None or len(g) < 2:
        from gnss_ins.errors import InputError

        raise InputError("the drive has fewer than 2 GNSS fixes")
    ok = np.isfinite(g.lat_deg) & np.isfinite(g.lon_deg)
    alt = np.nan_to_num(g.alt_m, nan=0.0)
    i0 = int(np.argmax(ok))
    frame = LocalFrame(float(g.lat_deg[i0]), float(g.lon_deg[i0]), float(alt[i0]))
    enu = np.full((len(g), 3), np.nan)
    enu[ok] = frame.to_enu(g.lat_deg[ok], g.lon_deg[ok], alt[ok])
    return Drive(
        rec,
        first_message_ns(rec),
        frame,
        g.stamp_ns,
        enu,
        truth,
        params,
        reading=reading_summary(rec.report),
    )


def load_drive(spec: DriveSpec) -> Drive:
    """The drive of ``spec``: from this worker's cache, read, or simulated."""
    if spec.sim is not None:
        from gnss_ins.sim.simulate import as_read, simulate

        result = simulate(spec.sim)
        return _make_drive(as_read(result, spec.read), result.truth, result.params)
    with _LOCK:
        if spec in _CACHE:
            _CACHE.move_to_end(spec)
            return _CACHE[spec]
    from gnss_ins.io.load import load_recording

    rec = load_recording(
        [Path(p) for p in spec.paths],
        spec.read,
        [Path(p) for p in spec.msg_dirs],
        dict(spec.topics),
    )
    truth = params = None
    if spec.truth is not None:
        from gnss_ins.io.trajectory import load_truth

        truth, params = load_truth(Path(spec.truth))
    drive = _make_drive(rec, truth, params)
    with _LOCK:
        _CACHE[spec] = drive
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return drive


def _withheld_metrics(score: WithheldScore) -> dict[str, Any]:
    return {
        "withheld_median_m": score.stat("median"),
        "withheld_p95_m": score.stat("p95"),
        "withheld_max_m": score.stat("max"),
        "withheld_n": score.n,
        "time_offset_s": score.offset_s,
        "alignment_median_m": score.align_median_m,
        "withheld_nll": score.nll,
        "prediction_median_m": score.prediction_median_m,
        "error_over_sigma_rms": score.sigma_ratio_rms,
    }


def smoother_withheld(
    drive: Drive, pb: Problem, sol: Solution, withheld: NDArray[np.bool_]
) -> WithheldScore:
    """The smoother's solve at the drive's ``withheld`` fixes (in the drive's frame), with
    its prediction of them when the solve has marginals (:mod:`gnss_ins.eval.withheld`)."""
    from gnss_ins.smoother.predict import antenna_track, withheld_predictive

    stamps, ant = antenna_track(pb, sol)
    ant_here = drive.frame.to_enu(*pb.frame.to_geodetic(ant))
    return score_withheld(
        stamps,
        ant_here,
        drive.fix_stamp_ns,
        drive.fix_enu_m,
        withheld,
        track_vel_enu_mps=sol.v,
        predictive=withheld_predictive(pb, sol),
    )


def _truth_metrics(
    traj: Trajectory,
    drive: Drive,
    outages: tuple[tuple[float, float], ...],
    estimates: dict[str, Any],
) -> dict[str, Any]:
    truth, tp = drive.truth, drive.truth_params
    if truth is None or tp is None:  # pragma: no cover (called only for drives with truth)
        raise ValueError("the drive has no truth to score against")
    ev = trajectory_errors(traj, truth, list(outages), drive.first_ns)
    out: dict[str, Any] = {
        "horizontal_rmse_m": ev["horizontal"]["rmse_m"],
        "horizontal_max_m": ev["horizontal"]["max_m"],
        "relative_10s_rms_m": ev.get("relative_10s_rms_m", float("nan")),
        "heading_rmse_deg": ev["heading_rmse_deg"],
        "x_c_error_m": estimates["x_c_m"] - float(tp["x_c_m"]),
        "gnss_latency_error_s": estimates["gnss_latency_s"] - float(tp["gnss"]["latency_s"]),
    }
    if "arm_m" in estimates:
        arm = np.asarray(estimates["arm_m"]) - np.asarray(tp["body_p_antenna_m"])
        out["antenna_arm_error_m"] = float(np.linalg.norm(arm))
    if "hard_iron_t" in estimates:
        d = np.asarray(estimates["hard_iron_t"]) - np.asarray(tp["mag"]["hard_iron_t"])
        field_t = float(np.linalg.norm(tp["mag"]["earth_field_enu_t"]))
        out["hard_iron_error_fraction"] = float(np.linalg.norm(d[:2]) / field_t)
    return out


def _run_smoother(spec: RunSpec, drive: Drive) -> dict[str, Any]:
    from gnss_ins.factors.residuals import ARM, HARD, LATENCY, XC
    from gnss_ins.smoother.drive import mag_model_from, smooth_recording

    cfg = spec.smoother
    mag = None
    if spec.calibration is not None:
        mag = mag_model_from(spec.calibration, cfg, f"study ({spec.calibration.method})")
    pb, sol, traj, _ = smooth_recording(drive.rec, cfg, outages_s=list(spec.outages), mag_model=mag)
    c = sol.calib
    est: dict[str, Any] = {
        "x_c_m": float(c[XC]),
        "gnss_latency_s": float(c[LATENCY]),
        "arm_m": c[ARM],
        "hard_iron_t": pb.mag_model.hard_iron_t + np.append(c[HARD], 0.0),
    }
    out = {k: est[k] for k in ESTIMATES}
    withheld = drive.withheld(spec.outages)
    if withheld.any():
        out |= _withheld_metrics(smoother_withheld(drive, pb, sol, withheld))
    if drive.truth is not None:
        out |= _truth_metrics(traj, drive, spec.outages, est)
    return out


def _run_baseline(spec: RunSpec, drive: Drive) -> dict[str, Any]:
    from gnss_ins.baseline.core import compute_baseline
    from gnss_ins.baseline.gps import Outage

    cfg = spec.baseline
    cal = spec.calibration
    if cal is None:  # the drive calibrates itself (the baseline's reported fallback)
        if not drive.self_calibration:
            from gnss_ins.calib.drive import calibrate_recording

            sources = [str(s) for s in drive.rec.report.sources]
            drive.self_calibration.append(
                calibrate_recording(drive.rec, cfg.calib, cfg.stationary, sources)
            )
        cal = drive.self_calibration[0]
    res = compute_baseline(drive.rec, cal, cfg, [Outage(s, d) for s, d in spec.outages])
    est = {"x_c_m": float(res.x_c.x_c_m), "gnss_latency_s": float(res.numbers["gps"]["latency_s"])}
    out = dict(est)
    withheld = drive.withheld(spec.outages)
    if withheld.any():
        out |= _withheld_metrics(
            score_trajectory(
                res.trajectory, drive.frame, drive.fix_stamp_ns, drive.fix_enu_m, withheld
            )
        )
    if drive.truth is not None:
        out |= _truth_metrics(res.trajectory, drive, spec.outages, est)
    return out


ESTIMATORS = {"smoother": _run_smoother, "baseline": _run_baseline}


def error_text(err: BaseException) -> str:
    """A failed row's ``error``: the exception's class and message, and for one that is not
    the tool's own (a bug or a library's failure) where it was raised, file, line and
    function, so a row read later says where to look."""
    text = f"{type(err).__name__}: {err}"
    if not isinstance(err, GnssInsError):
        frames = traceback.extract_tb(err.__traceback__)
        if frames:
            last = frames[-1]
            text += f" (at {Path(last.filename).name}:{last.lineno} in {last.name})"
    return text.replace("\n", " ")[:500]


def run_task(spec: RunSpec) -> list[dict[str, Any]]:
    """Run every estimator of ``spec``; one row each (see the module docstring)."""
    base: dict[str, Any] = {
        "run": spec.index,
        "run_id": spec.run_id,
        "input": spec.drive.label,
        **dict(spec.params),
        "seed": spec.seed,
    }
    t = time.perf_counter()
    try:
        drive = load_drive(spec.drive)
        drive_error = ""
    except Exception as err:  # any failure is recorded with its run; the study goes on
        drive, drive_error = None, error_text(err)
    read_s = time.perf_counter() - t
    reading = None  # a file drive's counts go back once per drive and worker (reading.json)
    if drive is not None:
        base["read_dropped"] = reading_dropped(drive.reading)
        with _LOCK:
            if spec.drive.sim is None and not drive.reading_sent:
                reading, drive.reading_sent = drive.reading, True
    rows = []
    for name in spec.estimators:
        t = time.perf_counter()
        row = {**base, "estimator": name, "status": "ok", "error": ""}
        if drive is None:
            row |= {"status": "failed", "error": drive_error}
        else:
            try:
                row |= ESTIMATORS[name](spec, drive)
            except Exception as err:  # recorded, as above
                row |= {"status": "failed", "error": error_text(err)}
        row["runtime_s"] = time.perf_counter() - t + read_s / len(spec.estimators)
        rows.append(row)
    if reading is not None and rows:
        rows[0]["reading"] = reading
    return rows
