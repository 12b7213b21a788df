"""A puck that sends GLL only (as the course's report logged the BU-353S4): recorded fixes
that read back as 2-D fixes; GSV's satellites shown by inspect."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drivers.emulator import LineEmulator, PtyPort, PuckSecond, puck_script
from drivers.recorder import RecordOptions
from gnss_ins.io.load import load_recording
from gnss_ins.runs.inspect import format_text, inspect_inputs
from tests.drivers.conftest import Harness

MakeHarness = Callable[[RecordOptions], Harness]


def _seconds(n: int) -> list[PuckSecond]:
    return [
        PuckSecond(64783.0 + k, 42.337 + 1e-5 * k, -71.0895, speed_mps=1.1, course_deg=0.0)
        for k in range(n)
    ]


def _record(
    tmp_path: Path, harness: MakeHarness, emulators: list[LineEmulator], sentences: tuple[str, ...]
) -> tuple[Path, LineEmulator]:
    emu = LineEmulator(
        PtyPort(tmp_path / "gps"),
        puck_script(_seconds(6), sentences, rate_hz=10.0),
        baud=4800,
        autostart=False,
    )
    emu.start()
    emulators.append(emu)
    out = tmp_path / "gll.bag"
    h = harness(RecordOptions(out, gps_port=emu.port.path))
    h.wait_event("recording")
    emu.begin()
    h.wait_drained(gps=[emu])
    summary = h.finish()
    gps = summary.stream("gps")
    assert gps is not None and gps.samples == 6
    return out, emu


def test_a_gll_only_puck_records_2d_fixes(
    tmp_path: Path, harness: MakeHarness, emulators: list[LineEmulator]
) -> None:
    """Before: GLL alone gave no fixes at all."""
    out, emu = _record(tmp_path, harness, emulators, ("GLL",))
    assert len(emu.sent) == 6
    rec = load_recording([out], require=("gps",))
    g = rec.gnss
    assert g is not None and len(g) == 6
    assert np.allclose(g.lat_deg, 42.337 + 1e-5 * np.arange(6), atol=2e-6)  # 4 minute decimals
    assert np.isnan(g.alt_m).all() and g.fix_quality.tolist() == [1] * 6
    assert any(
        "6 raw lines are GLL, not GGA: 2-D fixes, the height unknown" in n for n in rec.report.notes
    )
    assert any("vertical is held level" in n for n in rec.report.notes)


def test_gll_vtg_gsv_puck_and_inspect_shows_the_sky(
    tmp_path: Path, harness: MakeHarness, emulators: list[LineEmulator]
) -> None:
    out, _ = _record(tmp_path, harness, emulators, ("GLL", "VTG", "GSV"))
    report = inspect_inputs([out])
    (nmea,) = report["inputs"][0]["nmea"]
    assert nmea["sentences"] == {"GLL": 6, "GSV": 12, "VTG": 6}
    sky = nmea["satellites_in_view"]
    assert sky["sets"] == 6 and sky["in_view_median"] == 6 and sky["tracked_median"] == 5
    assert sky["snr_dbhz_median"] == 35.0 and sky["snr_dbhz_max"] == 42.0
    text = format_text(report)
    assert (
        "satellites in view (GSV, 6 sets): median 6 (6-6), tracked 5, SNR median 35 dB-Hz" in text
    )
    rec = load_recording([out], require=("gps",))
    assert rec.gnss is not None and len(rec.gnss) == 6 and math.isnan(float(rec.gnss.alt_m[0]))
