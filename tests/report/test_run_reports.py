"""Both estimators' run folders as people and programs read them: strict summary.json with
the same names, the smoother's report, the console's last lines, the figure settings, and
the two report pages rendered by a real (headless) browser without a missing image.

The browser test needs Debian's ``chromium`` (``apt-get install chromium``; ``.ci/run``
installs it): skipped when no browser is installed, except under CI where it must run.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.factors.residuals import CALIB
from gnss_ins.io.jsonfile import SUMMARY_KEYS, json_text
from gnss_ins.report.settings import FigureSettings
from gnss_ins.report.smoother import correlations, write_smoother_report
from gnss_ins.runs.smooth import SmoothResult, run_smooth, smooth_text
from gnss_ins.sim.simulate import simulate, write_simulation

OUTAGE = (80.0, 20.0)
SIM_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"


PROGRESS: list[str] = []  # the fixture's progress lines


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SmoothResult]:
    """A 180 s city drive smoothed with a 20 s outage, the truth and the baseline beside."""
    PROGRESS.clear()
    root = tmp_path_factory.mktemp("reports")
    write_simulation(
        simulate(resolve_sim_config("circles", duration_s=120.0, seed=4)), root / "cal"
    )
    write_simulation(simulate(resolve_sim_config("city", duration_s=180.0, seed=5)), root / "sim")
    res = run_smooth(
        [root / "sim" / "drive.bag"],
        root / "run",
        config=SIM_CONFIG,
        calib_from=[root / "cal" / "drive.bag"],
        outages=[OUTAGE],
        truth=root / "sim" / "truth.csv",
        progress=PROGRESS.append,
    )
    return root / "run", res


def _strict(path: Path) -> dict[str, Any]:
    """Parse as strict JSON: NaN / Infinity are refused."""

    def refuse(name: str) -> None:
        raise ValueError(f"{path}: bare {name} is not JSON")

    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)
    return data


def test_summaries_are_strict_json_with_the_same_names(run: tuple[Path, SmoothResult]) -> None:
    out, _ = run
    smoother = _strict(out / "summary.json")
    baseline = _strict(out / "baseline" / "summary.json")
    for name in ("comparison.json", "eval.json", "calib.json"):
        _strict(out / name)
    for s, who in ((smoother, "smoother"), (baseline, "baseline")):
        assert s["estimator"] == who
        assert set(SUMMARY_KEYS) <= s.keys(), set(SUMMARY_KEYS) - s.keys()
    for key in SUMMARY_KEYS:  # the same kind of value under the same name
        assert type(smoother[key]) is type(baseline[key]) or None in (
            smoother[key],
            baseline[key],
        ), key
    assert smoother["version"] == baseline["version"]
    assert smoother["inputs"]["drive"] == baseline["inputs"]["drive"]
    assert smoother["inputs"]["gps_outages"] == baseline["inputs"]["gps_outages"] == ["80:20"]
    # the smoother's mounting roll has no σ: null, not NaN
    assert smoother["imu_mounting_sigma_deg"][0] is None
    # both estimate x_c of the simulated car (0.30 m) within their own 3σ + 2 cm
    for s in (smoother, baseline):
        assert abs(s["x_c_m"] - 0.30) < 3 * s["x_c_sigma_m"] + 0.02


SMOOTHER_SECTIONS = (
    "Results",
    "Drive",
    "Calibration",
    "Trajectory",
    "GNSS residuals",
    "IMU biases",
    "Speed",
    "Heading",
    "GPS outages",
    "Free-inertial time",
    "Against the truth (simulated drive)",
    "Solver",
    "Reading",  # what the reader counted and dropped (an appendix, as Solver)
    "Reading: the circles",  # the same of the --calib-from circles
)
BASELINE_SECTIONS = (
    "Summary",
    "Magnetometer calibration",
    "Heading",
    "Forward velocity",
    "ω·Ẋ, ÿ_obs and x_c",
    "Dead reckoning and the estimate",
)


def test_every_stage_is_timed_and_the_slow_ones_say_so(run: tuple[Path, SmoothResult]) -> None:
    out, res = run
    stages = _strict(out / "summary.json")["timings_s"]
    for key in (
        "reading_s",
        "calibration_s",
        "preintegration_s",
        "optimize_s",
        "marginals_s",
        "trajectory_s",
        "truth_s",
        "writing_s",
        "summary_s",
        "baseline_s",
        "report_s",
        "exports_s",
        "total_s",
    ):
        assert isinstance(stages.get(key), float) and stages[key] >= 0.0, key
    inner = sum(v for k, v in stages.items() if k != "total_s")
    assert inner <= stages["total_s"] + 1e-6  # the stages do not overlap
    assert res.summary["timings_s"] == stages  # the summary written last has them all
    # a line before each figure (the smoother's and the baseline's) and before the exports
    figures = sorted(p.stem for p in (out / "figures").glob("*.png"))
    for name in figures:
        assert f"figure {name}" in PROGRESS, name
    for name in sorted(p.stem for p in (out / "baseline" / "figures").glob("*.png")):
        assert f"baseline: figure {name}" in PROGRESS, name
    assert any(line.startswith("writing the exports") for line in PROGRESS)
    assert any(line.startswith("baseline: writing the exports") for line in PROGRESS)
    assert PROGRESS.index("drawing the figures and the report") < PROGRESS.index(
        f"figure {figures[0]}"
    )


def test_headline_numbers_come_first_then_the_warnings(run: tuple[Path, SmoothResult]) -> None:
    out, res = run
    page = re.sub(r'src="data:[^"]+"', "", (out / "report.html").read_text(encoding="utf-8"))
    titles = re.findall(r'<h2 id="s\d+">([^<]+)</h2>', page)
    assert tuple(titles) == SMOOTHER_SECTIONS
    results = page[page.index(">Results</h2>") : page.index(">Drive</h2>")]
    s = res.summary
    assert results.index("Headline numbers") < results.index('<div class="warn">')
    assert f"{s['x_c_m']:.3f} ± {s['x_c_sigma_m']:.3f} m" in results
    w = s["comparison"]["withheld_fix_error_m"]
    assert f"smoother {w['smoother']['median']:.2f} / {w['smoother']['max']:.2f} m" in results
    for warning in s["warnings"]:
        assert html.escape(warning) in results
    base = (out / "baseline" / "report.html").read_text(encoding="utf-8")
    assert tuple(re.findall(r'<h2 id="s\d+">([^<]+)</h2>', base))[:6] == BASELINE_SECTIONS
    # the baseline's map shows its outage only (elsewhere the estimate is the GPS itself)
    assert "The estimate (trajectory.csv) in each GPS outage" in base
    # the baseline's internal names are explained where they appear
    assert "aligned (complementary turned to the GPS on the first straight" in base
    assert "IMU axis (mounting yaw not removed)" in base


def test_every_figure_has_the_page_width(run: tuple[Path, SmoothResult]) -> None:
    """One size and one resolution for every figure of both reports: 11 in at 100 DPI, the
    page's 1100 px (the baseline's were 7 to 13 in wide, at 200 DPI)."""
    from PIL import Image as PILImage

    out, _ = run
    pngs = sorted((out / "figures").glob("*.png")) + sorted(
        (out / "baseline" / "figures").glob("*.png")
    )
    assert len(pngs) >= 16
    for png in pngs:
        with PILImage.open(png) as im:
            assert im.size[0] == 1100, png.name
            assert im.info.get("dpi", (100, 100))[0] == pytest.approx(100, abs=0.5), png.name


def test_the_baseline_is_drawn_under_the_smoother(run: tuple[Path, SmoothResult]) -> None:
    from gnss_ins.report.comparison import STYLES

    assert STYLES["baseline"]["zorder"] < STYLES["truth"]["zorder"] < STYLES["smoother"]["zorder"]
    _, res = run
    pb, sol = res.problem, res.solution
    used = pb.z_enu[sol.fix_used][:, :2]
    from gnss_ins.report.comparison import FixSets, trajectory_zoom_figure

    empty = np.zeros((0, 2))
    fig = trajectory_zoom_figure(
        [("smoother", sol.p[:, :2]), ("baseline", sol.p[:, :2] + 1.0)],
        FixSets(used, empty, empty, empty),
        used[10],
        20.0,
        "zoom",
    )
    whole, zoom = fig.axes
    by_label = {str(line.get_label()): line for line in zoom.lines}
    assert by_label["baseline"].get_zorder() < by_label["smoother"].get_zorder()
    fixes = by_label["GNSS fix used"]  # above the tracks, big enough to see
    assert fixes.get_zorder() > by_label["smoother"].get_zorder() and fixes.get_markersize() >= 5
    assert {str(x.get_label()) for x in whole.lines} >= {"smoother", "baseline", "GNSS fix used"}


def test_json_text_writes_null_for_nan() -> None:
    text = json_text({"a": float("nan"), "b": [np.float64("inf"), np.int64(3)], "c": np.bool_(1)})
    assert json.loads(text) == {"a": None, "b": [None, 3], "c": True}


def test_smoother_report_reads_like_a_report(run: tuple[Path, SmoothResult]) -> None:
    out, res = run
    page = (out / "report.html").read_text(encoding="utf-8")
    body = re.sub(r'src="data:[^"]+"', "", page)
    for title in SMOOTHER_SECTIONS:
        assert f">{title}" in body, title
    # the free-inertial prediction of the sim config's [imu] beside the outage's measured times
    assert "predicted, within 2 m" in body and "predicted, within 10 m" in body
    assert "outage at 80 s (20 s), smoother within 2 m" in body
    assert "outage at 80 s (20 s), baseline within 10 m" in body
    assert "sim/drive.bag" in body  # the drive's name and inputs
    assert "x_c_m" not in body and "gnss_latency_s" not in body  # labels, not keys
    assert "x_c (IMU ahead of the centre of rotation), m" in body
    # every figure file is on the page, each once
    figures = sorted((out / "figures").glob("*.png"))
    names = {p.stem for p in figures}
    assert {
        "trajectory",
        "gnss_residuals",
        "imu_biases",
        "speed",
        "heading_error",
        "uncertainty",
        "outage_1",
        "error_vs_truth",
    } <= names
    assert page.count("data:image/png;base64,") == len(figures)
    # the outage table holds both estimators' errors at the withheld fixes
    w = res.summary["comparison"]["withheld_fix_error_m"]
    row = f"{w['smoother']['median']:.2f} / {w['smoother']['max']:.2f} m"
    assert row in body and f"{w['baseline']['median']:.2f} / " in body
    # the hard iron used, with its σ (the correction's marginal)
    mc = res.summary["mag_calibration"]
    hx, sx = mc["hard_iron_t"][0] * 1e6, mc["hard_iron_sigma_t"][0] * 1e6
    assert 0 < sx < 5.0 and "hard iron (with the correction), ±1σ" in body
    assert f"{hx:.2f} ± {sx:.2f}, " in body
    # σ bands: the bias marginals exist and shrink nowhere to zero
    sb = res.solution.sigma_bias
    assert sb is not None and np.all(sb > 0)


def test_warnings_are_highlighted_and_printed(run: tuple[Path, SmoothResult]) -> None:
    out, res = run
    summary = dict(res.summary)
    summary["warnings"] = ["x_c 4.00 m is outside the plausible (-0.5, 3.0) m"]
    summary["stop_reason"] = "relative decrease below 1e-05"
    folder = out.parent / "warned"
    folder.mkdir()
    pb, sol = res.problem, res.solution
    page = write_smoother_report(
        folder, pb, sol, res.trajectory, None, None, summary, [OUTAGE], FigureSettings(dpi=40)
    ).read_text(encoding="utf-8")
    assert '<div class="warn"><p>⚠ x_c 4.00 m is outside' in page
    assert "(relative decrease below 1e-05)" in page
    text = smooth_text(summary, out)
    assert "warning: x_c 4.00 m is outside" in text
    assert "(relative decrease below 1e-05)" in text.splitlines()[0]


def test_console_last_lines(run: tuple[Path, SmoothResult]) -> None:
    out, res = run
    s = res.summary
    lines = res.text().splitlines()
    assert lines[-1] == f"report: {out / 'report.html'}"
    text = "\n".join(lines)
    assert f"x_c {s['x_c_m']:.3f} ± {s['x_c_sigma_m']:.3f} m" in text
    assert f"GNSS latency {s['gnss_latency_s']:.3f} ± {s['gnss_latency_sigma_s']:.3f} s" in text
    assert "IMU mounting yaw" in text and "antenna lever arm (forward, left, up)" in text
    w = s["comparison"]["withheld_fix_error_m"]
    assert (
        f"withheld fixes ({w['n']}), median / max: smoother {w['smoother']['median']:.2f}" in text
    )
    assert f"baseline {w['baseline']['median']:.2f}" in text
    assert "against the truth: horizontal RMSE smoother" in text
    assert not [ln for ln in lines if re.search(r"\d\.\d{5,}", ln)]  # rounded
    # Why the solve stopped, said once ("converged: relative cost decrease ...").
    assert lines[0].count("converged") == 1 and s["stop_reason"] in lines[0]
    # Without an outage the baseline's numbers still show: its distance from the smoother,
    # its x_c and mounting yaw with their σ.
    quiet = {**s, "comparison": {**s["comparison"], "withheld_fix_error_m": {"n": 0}}}
    b = s["baseline"]
    line = next(ln for ln in smooth_text(quiet, out).splitlines() if ln.startswith("  baseline:"))
    hd = s["comparison"]["horizontal_difference_m"]
    assert f"{hd['rms']:.2f} m RMS (max {hd['max']:.2f} m)" in line
    assert f"its x_c {b['x_c_m']:.3f} ± {b['x_c_sigma_m']:.3f} m" in line
    assert f"mounting yaw {b['imu_mounting_yaw_deg']:.2f} ± " in line


def test_correlations_from_the_covariance_or_the_summary() -> None:
    cov = np.eye(len(CALIB))
    cov[3, 4] = cov[4, 3] = -0.8  # latency and x_c
    cov[0, 1] = cov[1, 0] = 0.2
    assert correlations({}, cov) == [("latency", "x_c", pytest.approx(-0.8))]
    given = {
        "calibration_correlations": [
            {"a": "x_c_m", "b": "arm_x_m", "r": 0.43},
            {"a": "arm_z_m", "b": "p_z_m", "r": -0.99},
            {"a": "latency_s", "b": "arm_x_m", "r": None},
        ]
    }
    assert correlations(given, cov) == [
        ("lever arm z", "IMU height", -0.99),
        ("x_c", "lever arm x", 0.43),
    ]
    assert correlations({}, None) == []


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_figure_formats(run: tuple[Path, SmoothResult], fmt: str) -> None:
    out, res = run
    folder = out.parent / f"as-{fmt}"
    folder.mkdir()
    page = write_smoother_report(
        folder,
        res.problem,
        res.solution,
        res.trajectory,
        None,
        None,
        res.summary,
        [OUTAGE],
        FigureSettings(dpi=50, fmt=fmt),
    ).read_text(encoding="utf-8")
    files = sorted((folder / "figures").glob(f"*.{fmt}"))
    assert len(files) >= 6
    head = files[0].read_bytes()[:5]
    assert head == (b"%PDF-" if fmt == "pdf" else b"<?xml")
    if fmt == "svg":
        assert page.count("data:image/svg+xml;base64,") == len(files)
    else:  # the page shows the PNG copies
        assert page.count("data:image/png;base64,") == len(files)


# -- a real browser ------------------------------------------------------------------------

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
CHECK_IMAGES = """
<script>
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const out = document.createElement("pre");
  out.id = "image-check";
  const figs = Array.from(document.querySelectorAll("figure"));
  const bare = figs.filter(f => f.querySelectorAll("img").length !== 1).length;
  const heads = Array.from(document.querySelectorAll("h2")).map(h => h.textContent).join("|");
  out.textContent = `images ${imgs.length} broken ${bad.length} [${bad.join(",")}] ` +
    `figures ${figs.length} without-one-image ${bare} sections {${heads}}`;
  document.body.appendChild(out);
});
</script>
"""


def _browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("CI is set but no chromium is installed (.ci/run installs it)")
    pytest.skip("no headless browser installed (apt-get install chromium)")


def _chromium(browser: str, profile: Path, *args: str) -> subprocess.CompletedProcess[str]:
    profile.mkdir(parents=True, exist_ok=True)
    return subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--virtual-time-budget=20000",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.mark.parametrize("which", ["smoother", "baseline"])
def test_a_browser_renders_the_report_with_every_image(
    run: tuple[Path, SmoothResult], tmp_path: Path, which: str
) -> None:
    browser = _browser()
    out, _ = run
    page = out / "report.html" if which == "smoother" else out / "baseline" / "report.html"
    probe = tmp_path / "probe.html"
    probe.write_text(
        page.read_text(encoding="utf-8").replace("</body>", CHECK_IMAGES + "</body>"),
        encoding="utf-8",
    )
    dom = _chromium(browser, tmp_path / "profile", "--dump-dom", probe.as_uri())
    found = re.search(
        r"images (\d+) broken (\d+) \[([^\]]*)\] figures (\d+) without-one-image (\d+) "
        r"sections \{([^}]*)\}",
        dom.stdout,
    )
    assert found, f"no result from the browser: {dom.stderr[-2000:]}"
    n, broken, names = int(found[1]), int(found[2]), found[3]
    expected = page.read_text(encoding="utf-8").count("<img ")
    assert n == expected >= 8 and broken == 0, names
    assert int(found[4]) == n and int(found[5]) == 0  # every figure has its one image
    sections = tuple(found[6].split("|"))
    if which == "smoother":
        assert sections == SMOOTHER_SECTIONS
    else:
        assert sections[: len(BASELINE_SECTIONS)] == BASELINE_SECTIONS
    folder = out / "figures" if which == "smoother" else out / "baseline" / "figures"
    assert n == len(list(folder.glob("*.png")))  # each figure file is on the page
    shot = tmp_path / f"{which}.png"
    _chromium(
        browser,
        tmp_path / "profile2",
        f"--screenshot={shot}",
        "--window-size=1200,2400",
        page.as_uri(),
    )
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    keep = os.environ.get("GNSS_INS_KEEP_SCREENSHOTS")
    if keep:  # to look at them: GNSS_INS_KEEP_SCREENSHOTS=/some/folder pytest ...
        shutil.copy(shot, Path(keep) / shot.name)
