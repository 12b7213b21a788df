"""One rule for usable fixes and one meaning of ``--gps-outage``, in every estimator."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pytest

from gnss_ins.baseline.gps import valid_fixes
from gnss_ins.cli import build_parser
from gnss_ins.config.baseline import GpsConfig
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.errors import InputError
from gnss_ins.factors.problem import build_problem
from gnss_ins.fixes import OUTAGE_HELP, parse_outage, usable_fixes
from gnss_ins.series import FIX_UNKNOWN, GnssSeries
from gnss_ins.sim.simulate import simulate
from tests.smoother.test_smoother import SIM_CFG


def _series(quality: list[int], lat: list[float]) -> GnssSeries:
    n = len(quality)
    return GnssSeries(
        np.arange(n, dtype=np.int64) * 10**9,
        np.array(lat),
        np.full(n, -71.0),
        np.full(n, 10.0),
        np.array(quality, dtype=np.int64),
        np.full(n, 1.0),
        np.full(n, 8, dtype=np.int64),
    )


def test_the_rule() -> None:
    g = _series([0, 1, 2, 4, FIX_UNKNOWN, 1], [42.0, 42.0, 42.0, 42.0, 42.0, np.nan])
    assert usable_fixes(g).tolist() == [False, True, True, True, True, False]
    assert usable_fixes(g, 2).tolist() == [False, False, True, True, True, False]
    assert valid_fixes(g, GpsConfig()).tolist() == usable_fixes(g).tolist()


def test_outage_strings() -> None:
    o = parse_outage("120:30.5")
    assert (o.start_s, o.duration_s) == (120.0, 30.5)
    assert o.covers(np.array([119.9, 120.0, 150.4, 150.5])).tolist() == [False, True, True, False]
    for bad in ("120", "a:b", "10:0", "-5:10", "1:2:3", "nan:3"):
        with pytest.raises(InputError, match="--gps-outage"):
            parse_outage(bad)


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:  # argparse keeps its subcommands here
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no subcommands")


def test_gps_outage_has_one_text_in_every_command() -> None:
    helps = {}
    for name, sub in _subparsers(build_parser()).items():
        for action in sub._actions:
            if "--gps-outage" in action.option_strings:
                helps[name] = action.help
    assert {"smooth", "baseline"} <= set(helps)
    assert set(helps.values()) == {OUTAGE_HELP}
    assert "first message" in OUTAGE_HELP


def test_smoother_leaves_out_the_fixes_the_baseline_refuses() -> None:
    """Quality-0 fixes (NavSatFix NO_FIX) thrown 200 m off: neither estimator uses them."""
    r = simulate(resolve_sim_config("city", duration_s=120.0, seed=2))
    rec = r.recording
    g = rec.gnss
    assert g is not None
    bad = np.zeros(len(g), dtype=bool)
    bad[40:50] = True
    q = np.where(bad, 0, g.fix_quality)
    lat = np.where(bad, g.lat_deg + 0.002, g.lat_deg)
    g2 = dataclasses.replace(g, fix_quality=q, lat_deg=lat)
    pb = build_problem(dataclasses.replace(rec, gnss=g2), SIM_CFG)
    assert pb.fixes_unusable == 10
    assert any("10 GNSS fixes left out" in n for n in pb.notes)
    imu = rec.imu
    assert imu is not None
    inside = (g2.stamp_ns >= imu.stamp_ns[0]) & (g2.stamp_ns <= imu.stamp_ns[-1])
    assert int(pb.fix_used.sum()) == int(valid_fixes(g2, GpsConfig())[inside].sum())
    # the fix quality 0 is usable only when the config says so
    loose = dataclasses.replace(SIM_CFG, gnss=dataclasses.replace(SIM_CFG.gnss, min_fix_quality=0))
    assert build_problem(dataclasses.replace(rec, gnss=g2), loose).fixes_unusable == 0
    assert SmootherConfig().gnss.min_fix_quality == GpsConfig().min_fix_quality
