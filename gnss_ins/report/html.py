"""A self-contained HTML report: tables of numbers and PNG figures embedded as data URIs.

The page needs no network and no other file: styles are inline, every figure is read from
its PNG and embedded (base64). Text is escaped; tables are lists of (label, value) rows.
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
"""


@dataclass(frozen=True)
class Table:
    """A two-column table of labelled values (already formatted as text)."""

    caption: str
    rows: Sequence[tuple[str, str]]


@dataclass(frozen=True)
class Section:
    """A heading with paragraphs, tables and figures (PNG files)."""

    title: str
    paragraphs: Sequence[str] = ()
    tables: Sequence[Table] = ()
    figures: Sequence[tuple[Path, str]] = field(default_factory=tuple)  # (png, caption)


def _img(path: Path) -> str:
    try:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
    except OSError as err:
        raise OutputError(
            f"{path}: cannot read the figure for the report ({err.strerror})"
        ) from None
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'


def render_report(title: str, sections: Sequence[Section], footer: str = "") -> str:
    """The page as text."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    for sec in sections:
        parts.append(f"<h2>{html.escape(sec.title)}</h2>")
        parts += [f"<p>{html.escape(p)}</p>" for p in sec.paragraphs]
        for tab in sec.tables:
            parts.append(f"<table><caption>{html.escape(tab.caption)}</caption>")
            parts += [
                f'<tr><th>{html.escape(k)}</th><td class="v">{html.escape(v)}</td></tr>'
                for k, v in tab.rows
            ]
            parts.append("</table>")
        for png, caption in sec.figures:
            parts.append(
                f"<figure>{_img(png)}<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
    if footer:
        parts.append(f'<p class="note">{html.escape(footer)}</p>')
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(path: Path, title: str, sections: Sequence[Section], footer: str = "") -> Path:
    """Write the page to ``path`` (the caller decides about overwriting)."""
    path.write_text(render_report(title, sections, footer), encoding="utf-8")
    return path
