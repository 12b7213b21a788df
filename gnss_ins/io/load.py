"""The one entry point for reading: any mix of bags and CSV files into a Recording.

IMU and GPS often live in separate files (two ROS1 bags, an IMU CSV and a GPS CSV): pass
them all. Each file is read on its own; the streams are then put together by
:func:`gnss_ins.io.assemble.assemble`, which fails when a role has two candidates.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from gnss_ins.config import Config
from gnss_ins.errors import InputError
from gnss_ins.io.assemble import assemble
from gnss_ins.io.bagread import read_bag
from gnss_ins.io.native import NativeStream
from gnss_ins.recording import Recording

BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def read_streams(
    path: Path, msg_dirs: Sequence[Path] = (), topics: dict[str, str] | None = None
) -> tuple[list[NativeStream], list[str]]:
    """All native streams of one input file or rosbag2 folder, and its unused topics."""
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; check the path")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        from gnss_ins.io.csvread import read_csv

        return list(read_csv(path)), []
    if suffix in BAG_SUFFIXES or path.is_dir():
        contents = read_bag(path, msg_dirs, topics)
        return contents.streams, contents.other_topics
    raise InputError(
        f"{path}: unknown input kind '{suffix or 'no suffix'}'; expected a ROS1 .bag, a ROS2 "
        ".mcap/.db3 file or bag folder, or a .csv file"
    )


def load_recording(
    paths: Sequence[Path | str],
    cfg: Config | None = None,
    msg_dirs: Sequence[Path | str] = (),
    topics: dict[str, str] | None = None,
    require: Sequence[str] = ("imu", "gps"),
) -> Recording:
    """Read one drive from one or more files.

    Args:
        paths: bag files, rosbag2 folders and/or CSV files of the same drive.
        cfg: configuration (defaults when None).
        msg_dirs: folders with ``<pkg>/msg/*.msg`` for ROS2 sqlite3 bags without definitions.
        topics: ``{"imu"|"mag"|"gps": topic}`` to choose among several candidates.
        require: roles that must be found.

    Raises:
        GnssInsError subclasses for every expected problem (see :mod:`gnss_ins.errors`).
    """
    if not paths:
        raise InputError("no input given; pass one or more bag or CSV files")
    cfg = cfg or Config()
    dirs = [Path(d) for d in msg_dirs]
    streams: list[NativeStream] = []
    other: list[str] = []
    for p in paths:
        s, o = read_streams(Path(p), dirs, topics)
        streams.extend(s)
        other.extend(f"{p}:{t}" for t in o)
    return assemble(streams, cfg, [str(p) for p in paths], other, require)
