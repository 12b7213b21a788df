"""The reports' reading section: what the reader counted, noted and warned about.

One section for both estimators' pages, from the ``reading`` entry of their
``summary.json`` (:func:`gnss_ins.recording.reading_summary`): per stream its messages,
samples, rate, time base and every count; then the reader's notes. The reader's warnings
are in the page's warning box with the estimator's own; a page without such a box
(``allan``'s, a study's) asks for them in the section (``warnings=True``), and a page of
several recordings has one section each (``of``: the recording).
"""

from __future__ import annotations

from typing import Any

from gnss_ins.report.html import Section, Table


def reading_section(reading: dict[str, Any], of: str = "", warnings: bool = False) -> Section:
    """The section of one run's ``reading`` summary; ``of``: the recording, in the title;
    ``warnings``: the read's warnings in the section's box."""
    rows = []
    for s in reading.get("streams", []):
        counts = ", ".join(f"{k} {v}" for k, v in sorted(s["counts"].items()) if v)
        rows.append(
            (
                f"{s['role']}: {s['topic']}",
                f"{s['samples']} of {s['messages']}",
                f"{s['rate_hz']:.3g} Hz",
                s["decisions"].get("time_base", ""),
                counts or "none",
            )
        )
    dropped = ", ".join(f"{role} {n}" for role, n in reading.get("dropped", {}).items() if n)
    return Section(
        f"Reading: {of}" if of else "Reading",
        paragraphs=(
            "What the reader kept of each stream and every count of what it dropped, repaired "
            "or found suspicious (gnss-ins inspect shows the same with its evidence). Left out "
            f"in reading: {dropped or 'nothing'}.",
            *reading.get("notes", []),
        ),
        tables=(
            Table(
                "Streams",
                rows,
                header=("stream", "samples of messages", "rate", "time base", "counts"),
            ),
        ),
        warnings=tuple(reading.get("warnings", [])) if warnings else (),
    )
