"""A self-contained HTML report: tables of numbers and figures embedded as data URIs.

The page needs no network and no other file: styles are inline, every figure is embedded
(base64) from its :class:`Image` (the bytes drawn for the page) or read from its PNG or SVG
file. Text is escaped; tables are rows of text whose
first cell is the label; warnings are drawn in a highlighted box after the section's text
and tables (the numbers first, then what to be careful about), before its figures.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gnss_ins.errors import OutputError

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1150px; margin: 2em auto; color: #222;
       line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.7em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; } td.v { font-family: ui-monospace, monospace; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; } p.note { color: #555; font-size: 0.92em; }
caption { text-align: left; font-weight: 600; padding-bottom: 0.2em; white-space: nowrap; }
th { white-space: nowrap; }
div.warn { background: #fff4d6; border-left: 5px solid #e0a000; padding: 0.5em 1em;
           margin: 0.8em 0; } div.warn p { margin: 0.25em 0; }
nav { font-size: 0.92em; } nav a { margin-right: 1em; }
"""


@dataclass(frozen=True)
class Table:
    """Rows of text (already formatted); the first cell of a row is its label.

    ``header``: the column titles, when the table has more than label and value.
    """

    caption: str
    rows: Sequence[Sequence[str]]
    header: Sequence[str] = ()


@dataclass(frozen=True)
class Image:
    """A figure as the page shows it: its bytes and MIME type, and the file it was saved to
    (the figure in ``figures/``, maybe at another resolution or in another format)."""

    data: bytes
    mime: str
    path: Path


@dataclass(frozen=True)
class Section:
    """A heading with paragraphs, tables, warnings (highlighted) and figures, in that order."""

    title: str
    paragraphs: Sequence[str] = ()
    tables: Sequence[Table] = ()
    figures: Sequence[tuple[Path | Image, str]] = field(default_factory=tuple)  # (image, caption)
    warnings: Sequence[str] = ()


MIME = {".png": "image/png", ".svg": "image/svg+xml"}


def _img(image: Path | Image) -> str:
    if isinstance(image, Image):
        data = base64.b64encode(image.data).decode("ascii")
        return f'<img alt="{html.escape(image.path.stem)}" src="data:{image.mime};base64,{data}">'
    path = image
    mime = MIME.get(path.suffix.lower())
    if mime is None:
        raise OutputError(f"{path}: a report page shows PNG or SVG figures only")
    try:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
    except OSError as err:
        raise OutputError(
            f"{path}: cannot read the figure for the report ({err.strerror})"
        ) from None
    return f'<img alt="{html.escape(path.stem)}" src="data:{mime};base64,{data}">'


def render_report(title: str, sections: Sequence[Section], footer: str = "") -> str:
    """The page as text."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    if len(sections) > 2:
        links = " ".join(
            f'<a href="#s{i}">{html.escape(sec.title)}</a>' for i, sec in enumerate(sections)
        )
        parts.append(f"<nav>{links}</nav>")
    for i, sec in enumerate(sections):
        parts.append(f'<h2 id="s{i}">{html.escape(sec.title)}</h2>')
        parts += [f"<p>{html.escape(p)}</p>" for p in sec.paragraphs]
        for tab in sec.tables:
            parts.append(f"<table><caption>{html.escape(tab.caption)}</caption>")
            if tab.header:
                parts.append(
                    "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in tab.header) + "</tr>"
                )
            for label, *values in tab.rows:
                cells = "".join(f'<td class="v">{html.escape(v)}</td>' for v in values)
                parts.append(f"<tr><th>{html.escape(label)}</th>{cells}</tr>")
            parts.append("</table>")
        if sec.warnings:  # after the numbers they are about
            said = "".join(f"<p>⚠ {html.escape(w)}</p>" for w in sec.warnings)
            parts.append(f'<div class="warn">{said}</div>')
        for image, caption in sec.figures:
            parts.append(
                f"<figure>{_img(image)}<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
    if footer:
        parts.append(f'<p class="note">{html.escape(footer)}</p>')
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(path: Path, title: str, sections: Sequence[Section], footer: str = "") -> Path:
    """Write the page to ``path`` (the caller decides about overwriting)."""
    path.write_text(render_report(title, sections, footer), encoding="utf-8")
    return path
