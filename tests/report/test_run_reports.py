"""Both estimators' run folders as people and programs read them: strict summary.json with
the same names, the smoother's report, the console's last lines, the figure settings, and
the two report pages rendered by a real (headless) browser without a missing image.

The browser test needs Debian's ``chromium`` (``apt-get install chromium``; ``.ci/run``
installs it): skipped when no browser is installed, except under CI where it must run.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.io.jsonfile import SUMMARY_KEYS, json_text
from gnss_ins.report.settings import FigureSettings
from gnss_ins.sim.run import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother.report import correlations, write_smoother_report
from gnss_ins.smoother.run import SmoothResult, run_smooth, smooth_text

OUTAGE = (80.0, 20.0)
SIM_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SmoothResult]:
    """A 180 s city drive smoothed with a 20 s outage, the truth and the baseline beside."""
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


def test_json_text_writes_null_for_nan() -> None:
    text = json_text({"a": float("nan"), "b": [np.float64("inf"), np.int64(3)], "c": np.bool_(1)})
    assert json.loads(text) == {"a": None, "b": [None, 3], "c": True}


def test_smoother_report_reads_like_a_report(run: tuple[Path, SmoothResult]) -> None:
    out, res = run
    page = (out / "report.html").read_text(encoding="utf-8")
    body = re.sub(r'src="data:[^"]+"', "", page)
    for title in (
        "Drive",
        "Calibration",
        "Trajectory",
        "GNSS residuals",
        "IMU biases",
        "Speed",
        "Heading",
        "GPS outages",
        "Against the truth",
        "Free-inertial time",
        "Solver",
    ):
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
    assert not any(re.search(r"\d\.\d{5,}", line) for line in lines)  # rounded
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
    cov = np.eye(12)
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
  out.textContent = `images ${imgs.length} broken ${bad.length} [${bad.join(",")}]`;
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
    found = re.search(r"images (\d+) broken (\d+) \[([^\]]*)\]", dom.stdout)
    assert found, f"no result from the browser: {dom.stderr[-2000:]}"
    n, broken, names = int(found[1]), int(found[2]), found[3]
    expected = page.read_text(encoding="utf-8").count("<img ")
    assert n == expected >= 8 and broken == 0, names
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
