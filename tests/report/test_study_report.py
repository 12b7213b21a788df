"""The study report as a reader meets it: the headline figure first, one compact table per
estimator and duration (median, worst fix, runs, error/σ), the path once, the detail
figures, and every image loaded by a real (headless) browser.

Drawn from known ``results.csv`` rows, so every number on the page is checked against the
values it was made from.
"""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gnss_ins.allan.inertial import ImuNoiseTerms, horizontal_error_m, horizontal_error_nhc_m
from gnss_ins.report.study import duration_table, write_study_report
from tests.report.test_run_reports import CHECK_IMAGES, _browser, _chromium

DRIVE = "/data/some/long/path/to/drive1.bag"
DURATIONS = (10.0, 30.0, 90.0)
WINDOWS = 4


def _rows() -> list[dict[str, str]]:
    """Two estimators, three durations, four places; the smoother's error/σ and fixes known."""
    rng = np.random.default_rng(3)
    rows = []
    run = 0
    for d in DURATIONS:
        for w in range(WINDOWS):
            for est, scale in (("smoother", 0.05), ("baseline", 0.6)):
                med = scale * d * (1.0 + 0.1 * w)
                rows.append(
                    {
                        "run": str(run),
                        "run_id": f"id{run}",
                        "input": DRIVE,
                        "duration_s": f"{d:g}",
                        "window": str(w),
                        "start_s": f"{100.0 * w:g}",
                        "seed": "",
                        "estimator": est,
                        "status": "ok",
                        "error": "",
                        "withheld_median_m": f"{med:.6g}",
                        "withheld_max_m": f"{2.5 * med:.6g}",
                        "withheld_n": str(int(d)),
                        "error_over_sigma_rms": f"{0.5 + 0.1 * w:.3g}" if est == "smoother" else "",
                        "time_offset_s": f"{rng.normal(0.0, 0.01):.3g}",
                        "x_c_m": "0.93",
                    }
                )
            run += 1
    return rows


TERMS = ImuNoiseTerms(gyro_white_radps_rthz=2e-3, accel_white_mps2_rthz=4e-2)


def test_the_compact_table_holds_median_worst_runs_and_error_over_sigma() -> None:
    rows = _rows()
    table = duration_table(rows)
    assert [(r.estimator, r.duration_s) for r in table] == [("smoother", d) for d in DURATIONS] + [
        ("baseline", d) for d in DURATIONS
    ]
    sm30 = table[1]
    meds = [0.05 * 30 * (1 + 0.1 * w) for w in range(WINDOWS)]
    assert sm30.median_m == pytest.approx(np.median(meds), rel=1e-5)
    assert sm30.worst_m == pytest.approx(2.5 * max(meds), rel=1e-5)
    assert (sm30.low_m, sm30.high_m) == pytest.approx((min(meds), max(meds)), rel=1e-5)
    assert sm30.runs == WINDOWS and sm30.failed == 0 and sm30.fixes == 30 * WINDOWS
    z = np.array([0.5 + 0.1 * w for w in range(WINDOWS)])  # equal fixes per run: plain RMS
    assert sm30.error_over_sigma == pytest.approx(np.sqrt(np.mean(z**2)), rel=1e-3)
    assert np.isnan(table[3].error_over_sigma)  # the baseline has no σ
    # A failed run is counted, not scored.
    rows[0] |= {"status": "failed", "withheld_median_m": "", "error": "boom"}
    first = duration_table(rows)[3 if rows[0]["estimator"] == "baseline" else 0]
    assert first.failed == 1 and first.runs == WINDOWS - 1


def test_the_page_puts_the_figure_first_and_the_path_once(tmp_path: Path) -> None:
    rows = _rows()
    files = write_study_report(
        tmp_path, "outage", rows, [], ["duration_s", "window", "start_s"], {}, TERMS, 7.3
    )
    names = [p.name for p in files]
    assert names == ["error_vs_duration.png", "error_cdf.png", "worst_fix.png", "report.html"]
    page = (tmp_path / "report.html").read_text(encoding="utf-8")
    headings = re.findall(r"<h2 id=\"s\d+\">([^<]*)</h2>", page)
    assert headings[:3] == [
        "Study: outage: error vs outage duration",
        "By estimator and duration",
        "Distribution and worst fixes",
    ]
    first_img, first_table = page.index("<img "), page.index("<table>")
    assert page.index('<img alt="error_vs_duration"') == first_img < first_table
    assert page.count(DRIVE) == 1  # the path once, not on every row
    assert page.count("<tr><th>") == 1 + 2 * len(DURATIONS)  # the header, a row per pair
    assert "<th>error/σ</th>" in page and "smoother, 30 s" in page
    z = np.sqrt(np.mean(np.array([0.5, 0.6, 0.7, 0.8]) ** 2))
    assert f"{z:.2f} at 30 s (conservative)" in page  # what error/σ says, in words
    assert "7.3 m/s" in page  # the speed of the non-holonomic bound


def test_the_headline_figure_draws_every_run_and_both_bounds(tmp_path: Path) -> None:
    """Every run is a point (not a band), and the bounds are the noise model's curves."""
    from matplotlib.figure import Figure

    import gnss_ins.report.study as study

    drawn: list[Figure] = []

    def keep(fig: Figure, path: Path, settings: object = None) -> SimpleNamespace:
        drawn.append(fig)
        return SimpleNamespace(path=path)

    rows = _rows()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(study, "save_figure", keep)
        study.duration_figure(rows, tmp_path / "x.png", TERMS, 7.3)
    (ax,) = drawn[0].axes
    points = [ln for ln in ax.get_lines() if ln.get_linestyle() == "None"]
    assert sum(len(ln.get_xdata()) for ln in points) == len(rows)  # a dot per run
    labels = {ln.get_label(): ln for ln in ax.get_lines()}
    free = labels["free inertial, 1σ (the smoother's IMU noise model)"]
    nhc = next(ln for k, ln in labels.items() if k.startswith("the same IMU held to the road"))
    t = np.asarray(free.get_xdata())
    assert np.allclose(free.get_ydata(), horizontal_error_m(TERMS, t))
    assert np.allclose(nhc.get_ydata(), horizontal_error_nhc_m(TERMS, t, 7.3))
    assert np.all(np.asarray(nhc.get_ydata()) < np.asarray(free.get_ydata()))
    legend = {t.get_text() for t in ax.get_legend().get_texts()}
    assert legend <= set(labels)  # the legend names only lines that are drawn


def test_the_cdf_has_a_colour_per_estimator_and_a_style_per_duration(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    import gnss_ins.report.study as study

    drawn: list[Figure] = []

    def keep(fig: Figure, path: Path, settings: object = None) -> SimpleNamespace:
        drawn.append(fig)
        return SimpleNamespace(path=path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(study, "save_figure", keep)
        study.cdf_figure(_rows(), "withheld_median_m", tmp_path / "x.png")
    lines = drawn[0].axes[0].get_lines()
    assert len(lines) == 2 * len(DURATIONS)
    by_est: dict[str, set[object]] = {}
    by_dur: dict[str, set[object]] = {}
    for ln in lines:
        est, dur = str(ln.get_label()).split(", ")
        by_est.setdefault(est, set()).add(ln.get_color())
        by_dur.setdefault(dur, set()).add(str(ln.get_linestyle()))
    assert all(len(c) == 1 for c in by_est.values()) and len(by_est) == 2
    assert {next(iter(c)) for c in by_est.values()} == {"C0", "C1"}
    assert all(len(s) == 1 for s in by_dur.values())
    assert len({next(iter(s)) for s in by_dur.values()}) == len(DURATIONS)


def test_a_browser_renders_the_study_report_with_every_image(tmp_path: Path) -> None:
    browser = _browser()
    out = tmp_path / "study"
    out.mkdir()
    write_study_report(out, "outage", _rows(), [], ["duration_s"], {}, TERMS, 7.3)
    page = out / "report.html"
    probe = tmp_path / "probe.html"
    probe.write_text(
        page.read_text(encoding="utf-8").replace("</body>", CHECK_IMAGES + "</body>"),
        encoding="utf-8",
    )
    dom = _chromium(browser, tmp_path / "profile", "--dump-dom", probe.as_uri())
    found = re.search(r"images (\d+) broken (\d+) \[([^\]]*)\]", dom.stdout)
    assert found, f"no result from the browser: {dom.stderr[-2000:]}"
    assert int(found[1]) == 3 and int(found[2]) == 0, found[3]
    # The first thing in the rendered page after the title and the links is the figure.
    body = dom.stdout[dom.stdout.index("<body>") :]
    assert body.index("<img ") < body.index("<table>")
