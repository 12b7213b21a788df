"""The trajectory between the states (``smooth --rate``) against a noiseless simulated truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.conventions import enu_R_flu_from_vn_ypr
from gnss_ins.errors import ConfigError
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.factors.problem import MagModel, Problem, build_problem
from gnss_ins.factors.residuals import N_CALIB
from gnss_ins.io.load import load_recording
from gnss_ins.io.trajectory import output_grid
from gnss_ins.recording import Recording
from gnss_ins.sim.simulate import SimResult, simulate, write_simulation
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.smoother.solve import Solution
from gnss_ins.smoother.trajectory import grid_trajectory, rate_trajectory


@pytest.fixture(scope="module")
def noiseless(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimResult, Recording]:
    r = simulate(resolve_sim_config("city", duration_s=200.0, seed=2), noiseless=True)
    out = tmp_path_factory.mktemp("noiseless")
    write_simulation(r, out)
    return r, load_recording([out / "drive.bag"])


def _truth_solution(r: SimResult, pb: Problem) -> Solution:
    """A solution that is the truth at the states (zero bias: the drive is noiseless)."""
    tr = r.truth
    j = np.searchsorted(tr.stamp_ns, pb.stamps_ns)
    assert np.array_equal(tr.stamp_ns[j], pb.stamps_ns)  # states on IMU samples
    n = len(j)
    R = enu_R_flu_from_vn_ypr(tr.heading_deg[j], tr.pitch_deg[j], tr.roll_deg[j])
    p = pb.frame.to_enu(tr.lat_deg[j], tr.lon_deg[j], tr.alt_m[j])
    sig = np.linspace(1.0, 2.0, n)
    return Solution(
        R,
        p,
        tr.vel_enu_mps[j],
        np.zeros((n, 6)),
        np.zeros(N_CALIB),
        np.zeros((n, 3)),
        np.column_stack([sig, 2 * sig, 3 * sig]),
        np.radians(sig),
        None,
        np.ones(n),
        0,
        0.0,
        0.0,
        True,
    )


@pytest.mark.parametrize("rate_hz", [10.0, 40.0])
def test_the_imu_gives_the_truth_between_exact_states(
    noiseless: tuple[SimResult, Recording], rate_hz: float
) -> None:
    r, rec = noiseless
    assert rec.imu is not None
    pb = build_problem(rec, SmootherConfig())
    sol = _truth_solution(r, pb)
    rt = rate_trajectory(pb, sol, rec.imu, rate_hz)
    t = rt.trajectory
    assert np.all(np.diff(t.stamp_ns) > 0)
    between = ~rt.at_state
    assert between.sum() >= (rate_hz - 1.5) * (len(pb.t_s) - 1)
    # At the states: the states themselves.
    assert np.array_equal(t.stamp_ns[rt.at_state], pb.stamps_ns)
    assert np.array_equal(t.enu_m[rt.at_state], sol.p)
    # Between them (rows on IMU samples, so the truth there is exact): mm level.
    j = np.searchsorted(r.truth.stamp_ns, t.stamp_ns)
    assert np.array_equal(r.truth.stamp_ns[j], t.stamp_ns)
    truth_p = pb.frame.to_enu(r.truth.lat_deg[j], r.truth.lon_deg[j], r.truth.alt_m[j])
    err = np.linalg.norm(t.enu_m - truth_p, axis=1)
    assert err.max() < 2e-3  # measured 1.4 mm
    assert np.sqrt(np.mean(err[between] ** 2)) < 4e-4  # measured 0.28 mm
    dh = (t.heading_deg - r.truth.heading_deg[j] + 180.0) % 360.0 - 180.0
    assert np.abs(dh).max() < 1e-3
    assert np.abs(t.vel_enu_mps - r.truth.vel_enu_mps[j]).max() < 2e-3
    # The same rows from the states by linear interpolation are decimetres off in turns.
    st = pb.stamps_ns
    lin = np.column_stack([np.interp(t.stamp_ns, st, sol.p[:, k]) for k in range(3)])
    assert np.linalg.norm(lin - truth_p, axis=1).max() > 0.2
    # σ: interpolated linearly between the states' values.
    s = rt.sigma["sigma_north_m"]
    assert np.array_equal(s[rt.at_state], sol.sigma_p[:, 1])
    i = rt.state[between]
    lo, hi = sol.sigma_p[i, 1], sol.sigma_p[i + 1, 1]
    assert np.all((s[between] >= lo - 1e-12) & (s[between] <= hi + 1e-12))


def test_the_smoothed_trajectory_between_states_carries_only_the_states_errors(
    noiseless: tuple[SimResult, Recording],
) -> None:
    """A noiseless drive smoothed: between the states the error is the states' error
    interpolated, to the millimetre (the motion in between is the IMU's, exactly)."""
    r, rec = noiseless
    assert rec.imu is not None
    mag = MagModel(
        np.array(r.params["mag"]["soft_iron"]), np.array(r.params["mag"]["hard_iron_t"]), "truth"
    )
    pb, sol, _, _ = smooth_recording(
        rec, SmootherConfig(), mag_model=mag, declination_deg=r.params["declination_deg"]
    )
    rt = rate_trajectory(pb, sol, rec.imu, 10.0)
    t = rt.trajectory
    truth_p, _ = trajectory_at(r.truth, t.stamp_ns, pb.frame)
    err = t.enu_m - truth_p
    st = rt.at_state
    err_st = np.column_stack([np.interp(t.stamp_ns, t.stamp_ns[st], err[st, k]) for k in (0, 1)])
    dev = np.hypot(*(err[:, :2] - err_st).T)
    assert dev.max() < 2e-3  # measured 1.1 mm
    assert np.sqrt(np.mean(dev**2)) < 5e-4  # measured 0.22 mm
    assert np.hypot(*err[st, :2].T).max() > 10 * dev.max()  # the states' errors dominate


def test_rate_at_most_the_state_rate_gives_the_states(
    noiseless: tuple[SimResult, Recording],
) -> None:
    r, rec = noiseless
    assert rec.imu is not None
    pb = build_problem(rec, SmootherConfig())
    sol = _truth_solution(r, pb)
    rt = rate_trajectory(pb, sol, rec.imu, 1.0)
    assert rt.at_state.all() and np.array_equal(rt.trajectory.stamp_ns, pb.stamps_ns)
    for bad in (0.0, -5.0, float("nan")):
        with pytest.raises(ConfigError, match="--rate"):
            rate_trajectory(pb, sol, rec.imu, bad)


@pytest.mark.parametrize("rate_hz", [10.0, 7.0])
def test_the_grid_trajectory_is_the_propagated_one_on_the_common_grid(
    noiseless: tuple[SimResult, Recording], rate_hz: float
) -> None:
    """On the output grid (first IMU stamp + k / rate, the baseline's grid) the trajectory
    is the IMU propagation between exact states, to the millimetre; at 7 Hz the grid falls
    between the propagated rows (Hermite / geodesic interpolation over one IMU step)."""
    r, rec = noiseless
    assert rec.imu is not None
    pb = build_problem(rec, SmootherConfig())
    sol = _truth_solution(r, pb)
    gt = grid_trajectory(pb, sol, rec.imu, rate_hz)
    t = gt.trajectory
    grid = output_grid(rec.imu.stamp_ns, rate_hz)
    st = pb.stamps_ns
    assert np.array_equal(t.stamp_ns, grid[(grid >= st[0]) & (grid <= st[-1])])
    truth_p, truth_h = trajectory_at(r.truth, t.stamp_ns, pb.frame)
    err = np.linalg.norm(t.enu_m - truth_p, axis=1)
    assert err.max() < 2e-3  # measured 1.4 mm (10 Hz) and 1.4 mm (7 Hz)
    dh = (t.heading_deg - truth_h + 180.0) % 360.0 - 180.0
    assert np.abs(dh).max() < 2e-3
    s = gt.sigma["sigma_north_m"]
    assert s.min() >= sol.sigma_p[:, 1].min() and s.max() <= sol.sigma_p[:, 1].max()


@pytest.mark.slow
def test_both_estimators_write_one_grid(tmp_path: Path) -> None:
    """trajectory.csv of the smoother and of its baseline share their stamps (--rate 20);
    states.csv keeps the states."""
    from gnss_ins.io.trajectory import read_trajectory_csv
    from gnss_ins.runs.smooth import run_smooth

    sim = resolve_sim_config("circles", duration_s=90.0, seed=3)  # the baseline needs a circle
    write_simulation(simulate(sim), tmp_path / "s")
    out = tmp_path / "run"
    run_smooth([tmp_path / "s" / "drive.bag"], out, rate_hz=20.0)
    dense, dx = read_trajectory_csv(out / "trajectory.csv")
    base, _ = read_trajectory_csv(out / "baseline" / "trajectory.csv")
    states, sx = read_trajectory_csv(out / "states.csv")
    assert np.isin(dense.stamp_ns, base.stamp_ns).all()
    assert np.isin(base.stamp_ns, dense.stamp_ns).mean() > 0.99
    gaps = np.diff(dense.stamp_ns) / 1e9
    assert np.allclose(gaps, 0.05, atol=1e-9)
    assert (
        list(dx) == list(sx) == ["sigma_east_m", "sigma_north_m", "sigma_up_m", "sigma_heading_deg"]
    )
    assert np.all(np.diff(states.stamp_ns) > 0.5e9)  # the states at about 1 Hz


def test_smooth_refuses_a_bad_rate_before_reading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gnss_ins.cli import main

    out = tmp_path / "run"
    assert main(["smooth", str(tmp_path / "none.bag"), "-o", str(out), "--rate", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rate 0.0: expected a positive number" in err[0]
    assert not out.exists()
