"""``gnss-ins export``: a run folder's trajectory for evo, Google Earth, GIS or Foxglove."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import SubParsers
from gnss_ins.progress import Progress

_FORMAT_HELP = (
    "tum, kitti (evo); kml (Google Earth); gpx; geojson (QGIS); bag (ROS1), "
    "mcap (a ROS2 bag folder, for Foxglove / RViz)"
)


def add_parser(sub: SubParsers) -> None:
    from gnss_ins.io.export import DEFAULT_NAMES, FORMATS, FRAMES

    p = sub.add_parser(
        "export",
        help="write a run folder's trajectory as TUM, KITTI, KML, GPX, GeoJSON, bag or mcap",
        description="Hand a run to the tools of the field: evo (tum, kitti), Google Earth "
        "(kml), GIS (gpx, geojson), Foxglove / RViz (bag, mcap).",
    )
    p.add_argument(
        "run_folder",
        type=Path,
        metavar="RUN_FOLDER",
        help="the folder `gnss-ins smooth` or `gnss-ins baseline` wrote",
    )
    p.add_argument("--format", required=True, choices=FORMATS, help=_FORMAT_HELP)
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="EXPORT_FILE",
        help="output file (a folder for mcap); default: RUN_FOLDER/"
        + ", ".join(f"{v} ({k})" for k, v in DEFAULT_NAMES.items() if k in ("tum", "mcap"))
        + ", ... (tum/kitti with --frame base_link: <estimator>_base_link.tum)",
    )
    p.add_argument(
        "--truth",
        type=Path,
        metavar="TRUTH_CSV",
        help="truth.csv of a simulated drive (truth.json beside it): also export the truth "
        "at the run's stamps, in its frame (tum/kitti: to EXPORT_FILE_truth.tum / .kitti)",
    )
    p.add_argument(
        "--frame",
        choices=FRAMES,
        default="imu_link",
        help="tum/kitti: the frame to give: the IMU, the car (base_link: the rear-axle centre "
        "with the car's heading, from x_c and the mounting) or the GNSS antenna (the lever "
        "arm; compare it with --fixes)",
    )
    p.add_argument(
        "--fixes",
        action="store_true",
        help="tum: write the GNSS fixes instead (the antenna at each fix's time of validity "
        "as estimated; default RUN_FOLDER/gnss_fixes.tum): the reference for "
        "evo_ape on a real drive",
    )
    p.add_argument(
        "--points",
        action="store_true",
        help="geojson: a Point per row (time, heading, speed, σ) besides each LineString",
    )
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.io.export import export_run
    from gnss_ins.io.trajectory import load_truth

    truth = load_truth(args.truth)[0] if args.truth is not None else None
    res = export_run(
        args.run_folder,
        args.format,
        args.output,
        truth=truth,
        frame_id=args.frame,
        fixes=args.fixes,
        points=args.points,
        overwrite=args.overwrite,
        progress=Progress(quiet=args.quiet),
    )
    for note in res.notes:
        print(f"note: {note}")
    for path in res.paths:
        print(f"wrote {path}")
    return 0
