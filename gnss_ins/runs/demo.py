"""``gnss-ins demo``: the whole tool on simulated drives, with no data of your own.

Simulates a circles (calibration) drive and a city drive with known truth, calibrates the
magnetometer from the circles, smooths the city drive with a 30 s GPS outage (the
complementary baseline runs on the same data for comparison), evaluates both against the
truth, and prints where the report is and a five-line summary. The smoother uses
``configs/smoother-sim.toml``: the noise levels of the simulator's sensors. About 10 s here.

Everything goes into one folder (``gnss-ins-demo`` in the current folder by default), which
must be new or empty; ``overwrite`` replaces a previous demo's folder (one holding
``demo.json``, written last), never a folder of other files. Each part (the two
simulations, ``calib.json``, the run folder) is written aside and moved into place.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gnss_ins.config.sim import SIM_SMOOTHER_CONFIG, resolve_sim_config
from gnss_ins.io.output import check_folder_target, output_error
from gnss_ins.progress import silent
from gnss_ins.runs.calibrate import run_calibrate
from gnss_ins.runs.smooth import run_smooth
from gnss_ins.sim.simulate import simulate, write_simulation

CIRCLES_S = 150.0
CITY_S = 300.0
OUTAGE = (150.0, 30.0)
DEFAULT_FOLDER = Path("gnss-ins-demo")
MARKER = "demo.json"
PARTS = ("circles", "city", "calib.json", "run", MARKER)


def run_demo(
    out_dir: Path | None = None,
    seed: int = 1,
    progress: Callable[[str], None] | None = None,
    *,
    overwrite: bool = False,
) -> str:
    """Run the demo into ``out_dir`` (default ``gnss-ins-demo``); return the text."""
    say = progress or silent
    root = out_dir or DEFAULT_FOLDER
    check_folder_target(root, overwrite=overwrite, marker=MARKER)
    try:  # --overwrite: the previous demo's parts (the marker first: it says "complete")
        for name in PARTS[::-1]:
            part = root / name
            if part.is_dir():
                shutil.rmtree(part)
            else:
                part.unlink(missing_ok=True)
        root.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise output_error(err, root, "cannot remove the previous demo") from None
    say(f"simulating a {CIRCLES_S:g} s circles drive")
    circles = simulate(resolve_sim_config("circles", duration_s=CIRCLES_S, seed=seed))
    write_simulation(circles, root / "circles")
    say(f"simulating a {CITY_S:g} s city drive")
    city = simulate(resolve_sim_config("city", duration_s=CITY_S, seed=seed + 1))
    write_simulation(city, root / "city")
    say("calibrating the magnetometer from the circles")
    cal = run_calibrate([root / "circles" / "drive.bag"], root / "calib.json", progress=say)
    say(f"smoothing the city drive with a {OUTAGE[1]:g} s GPS outage")
    run = run_smooth(
        [root / "city" / "drive.bag"],
        root / "run",
        calib=cal.output,
        config=SIM_SMOOTHER_CONFIG,
        outages=[OUTAGE],
        truth=root / "city" / "truth.csv",
        progress=say,
    )
    s = run.summary
    comp = s.get("comparison", {})
    ts, tb = comp.get("truth", {}).get("smoother"), comp.get("truth", {}).get("baseline")
    gnss_err = city.clean.gnss_error_enu_m[city.cfg.gnss.first_fix_count :]
    raw = float(np.sqrt(np.mean(np.sum(gnss_err[:, :2] ** 2, axis=1))))
    field = float(np.linalg.norm(city.params["mag"]["earth_field_enu_t"]))
    hard_err = np.linalg.norm(
        cal.calibration.hard_iron_t[:2] - np.array(city.params["mag"]["hard_iron_t"][:2])
    )
    lines = [
        f"gnss-ins demo: simulated a {CIRCLES_S:.0f} s circles and a {CITY_S:.0f} s city "
        f"drive in {root}",
        f"  calibration: hard iron off by {100 * hard_err / field:.1f} % of |B|; smoother x_c "
        f"{s['x_c_m']:.3f} m (true {city.params['x_c_m']}), GNSS latency "
        f"{s['gnss_latency_s']:.2f} s (true {city.cfg.gnss.latency_s})",
    ]
    if ts and tb:
        lines.append(
            f"  horizontal RMSE: smoother {ts['horizontal']['rmse_m']:.2f} m, baseline "
            f"{tb['horizontal']['rmse_m']:.2f} m, raw GPS {raw:.2f} m; heading RMSE "
            f"smoother {ts['heading_rmse_deg']:.2f}°, baseline {tb['heading_rmse_deg']:.2f}°"
        )
        lines.append(
            f"  {OUTAGE[1]:.0f} s GPS outage: max error smoother "
            f"{ts['outages'][0]['max_m']:.2f} m, baseline {tb['outages'][0]['max_m']:.2f} m"
        )
    else:
        lines.append(f"  baseline not compared: {s.get('baseline_error', 'unknown')}")
    lines.append(
        f"  report: {root / 'run' / 'report.html'} (summary.json, comparison.json beside it)"
    )
    try:
        (root / MARKER).write_text(json.dumps({"summary": lines}, indent=2) + "\n", "utf-8")
    except OSError as err:
        raise output_error(err, root / MARKER) from None
    return "\n".join(lines)
