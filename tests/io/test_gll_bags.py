"""A lab bag whose raw GPS strings are GLL, not GGA: fixes with their quality, no height."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gnss_ins.io.lines import format_gll
from gnss_ins.io.load import load_recording
from tests.bagfactory import lab_rows, write_lab_bag


def test_raw_gll_strings_give_2d_fixes(tmp_path: Path) -> None:
    bag = lab_rows(n_gps=5)
    for k, g in enumerate(bag.gps):
        utc = (g.header_ns / 1e9) % 86400
        g.raw = format_gll(utc, g.lat_deg, g.lon_deg, valid=k != 2, mode="D" if k else "A")
    rec = load_recording([write_lab_bag(tmp_path / "gll.bag", bag)])
    g = rec.gnss
    assert g is not None and len(g) == 5
    assert g.fix_quality.tolist() == [1, 2, 0, 2, 2]  # GLL mode A/D; status V: no fix
    assert np.isnan(g.alt_m).all()  # the message's 10.0 is no measurement: GLL has no height
    gps = rec.report.stream("gps")
    assert gps is not None
    assert gps.counts["raw_ok"] == 5 and gps.counts["fix_from_gll"] == 5
    assert "raw_wrong_type" not in gps.counts and "raw_mismatch_position" not in gps.counts
    assert gps.decisions[1].value == "from raw GGA and GLL (5 fixes)"
    assert any("5 raw lines are GLL, not GGA: 2-D fixes" in n for n in rec.report.notes)


def test_gll_position_disagreeing_with_the_message_is_checked(tmp_path: Path) -> None:
    import pytest

    from gnss_ins.errors import RawLineError

    bag = lab_rows(n_gps=5)
    for g in bag.gps:
        g.raw = format_gll((g.header_ns / 1e9) % 86400, g.lat_deg + 0.01, g.lon_deg)
    with pytest.raises(RawLineError, match=r"5 of 5 raw lines disagree with the decoded latitude"):
        load_recording([write_lab_bag(tmp_path / "gll.bag", bag)])
