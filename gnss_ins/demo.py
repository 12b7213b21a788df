"""``gnss-ins demo``: the whole tool on simulated drives, with no data of your own.

Today: simulates a circles (calibration) drive and a city drive with known truth, and reads
the city bag back through the same reader and report as ``gnss-ins inspect``. Later stages
(calibrate, baseline, smooth, eval) join here as they land.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from gnss_ins.inspect import format_text, inspect_inputs
from gnss_ins.sim.run import simulate_command

CIRCLES_S = 90.0
CITY_S = 240.0


def run_demo(out_dir: Path | None = None, seed: int = 1) -> str:
    """Run the demo into ``out_dir`` (a new temporary folder when None); return the text."""
    root = out_dir or Path(tempfile.mkdtemp(prefix="gnss-ins-demo-"))
    parts = [f"gnss-ins demo: outputs in {root}", ""]
    parts.append(
        simulate_command(root / "circles", scenario="circles", duration_s=CIRCLES_S, seed=seed)
    )
    parts.append(simulate_command(root / "city", scenario="city", duration_s=CITY_S, seed=seed))
    parts += ["", "Reading the simulated city drive back (gnss-ins inspect):", ""]
    parts.append(format_text(inspect_inputs([root / "city" / "drive.bag"])))
    return "\n".join(parts)
