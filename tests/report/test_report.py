"""The report package: PNG figures on an Agg canvas and a self-contained HTML page."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.errors import OutputError
from gnss_ins.report import figures as fg
from gnss_ins.report.html import Section, Table, render_report, write_report

PNG = b"\x89PNG\r\n\x1a\n"


def test_figures_are_png(tmp_path: Path) -> None:
    t = np.linspace(0.0, 100.0, 2001)
    h = {"one": np.mod(10.0 * t, 360.0), "two": np.mod(10.0 * t + 5.0, 360.0)}
    figs = {
        "headings": fg.heading_figure(t, h, t[::40], np.mod(10.0 * t[::40], 360.0)),
        "errors": fg.heading_error_figure(t[::40], {"one": np.zeros(51)}),
        "velocity": fg.velocity_figure(t, t, np.abs(np.sin(t)), t[::40], np.ones(51), t < 10),
        "dr": fg.dead_reckoning_figure(
            np.c_[t, t], np.c_[t, t][::40], t[::40], np.ones(51), 2.0, 50.0
        ),
    }
    for name, fig in figs.items():
        image = fg.save_figure(fig, tmp_path / name, fg.FigureSettings(dpi=40))
        assert image.path.read_bytes()[:8] == PNG


def test_the_page_embeds_figures_and_escapes_text(tmp_path: Path) -> None:
    png = fg.save_figure(fg.new_figure(2, 2), tmp_path / "f", fg.FigureSettings(dpi=30))
    page = render_report(
        "A <title>",
        [Section("S & T", ["x < y"], [Table("numbers", [("a", "1 < 2")])], [(png, "cap")])],
        footer="end",
    )
    assert "A &lt;title&gt;" in page and "S &amp; T" in page and "1 &lt; 2" in page
    assert page.count("data:image/png;base64,") == 1
    assert 'src="f.png"' not in page and "http" not in page
    out = write_report(tmp_path / "r.html", "t", [Section("s")])
    assert out.read_text().startswith("<!DOCTYPE html>")


def test_a_missing_figure_is_an_output_error(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="cannot read the figure"):
        render_report("t", [Section("s", figures=[(tmp_path / "missing.png", "c")])])


def test_only_the_report_package_imports_matplotlib() -> None:
    root = Path(__file__).resolve().parents[2] / "gnss_ins"
    for path in root.rglob("*.py"):
        if "report" in path.relative_to(root).parts[:1]:
            continue
        text = path.read_text(encoding="utf-8")
        assert "import matplotlib" not in text and "from matplotlib" not in text, path
