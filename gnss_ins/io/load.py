"""The one entry point for reading: any mix of bags and CSV files into a Recording.

IMU and GPS often live in separate files (two ROS1 bags, an IMU CSV and a GPS CSV): pass
them all. Each file is read on its own; the streams are then put together by
:func:`gnss_ins.io.assemble.assemble`, which fails when a role has two candidates.

A role's topic may be chosen as ``TOPIC`` (in every file) or ``FILE:TOPIC`` (that file only:
the role is then read from no other file), for two files that use the same topic. A chosen
topic that no input holds is a :class:`~gnss_ins.errors.TopicError` listing the topics there
are.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from gnss_ins.config.common import Config
from gnss_ins.errors import InputError, TopicError
from gnss_ins.io.assemble import ROLE_OPTION, assemble
from gnss_ins.io.bagread import read_bag
from gnss_ins.io.native import NativeGps, NativeImu, NativeMag, NativeStream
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


def _refuse_repeats(paths: Sequence[Path | str]) -> None:
    """The same file twice (also through another spelling or a link) is a mistake."""
    seen: dict[Path, Path | str] = {}
    for p in paths:
        key = Path(p).resolve()
        if key in seen:
            same = f"{p}" if str(seen[key]) == str(p) else f"{p} and {seen[key]}"
            raise InputError(
                f"{same}: the same file is given twice; pass each file of the drive once"
            )
        seen[key] = p


def split_choice(value: str) -> tuple[str | None, str]:
    """``"FILE:TOPIC"`` -> (FILE, TOPIC); ``"TOPIC"`` -> (None, TOPIC). ROS topics hold no ':'."""
    file, sep, topic = value.rpartition(":")
    return (file, topic) if sep and file else (None, value)


def _plays(stream: NativeStream, role: str) -> bool:
    if role == "imu":
        return isinstance(stream, NativeImu)
    if role == "gps":
        return isinstance(stream, NativeGps)
    return isinstance(stream, NativeMag) or (
        isinstance(stream, NativeImu) and stream.mag is not None
    )


def _topics_for(
    path: Path | str, paths: Sequence[Path | str], topics: dict[str, str]
) -> dict[str, str]:
    """The per-file topic choices: ``""`` for a role chosen from another file (read none)."""
    out: dict[str, str] = {}
    for role, value in topics.items():
        file, topic = split_choice(value)
        if file is None:
            out[role] = topic
            continue
        if not any(Path(file).resolve() == Path(p).resolve() for p in paths):
            raise InputError(
                f"{ROLE_OPTION[role]} {value}: {file} is not one of the inputs "
                f"({', '.join(str(p) for p in paths)}); write FILE:TOPIC with one of them"
            )
        out[role] = topic if Path(file).resolve() == Path(path).resolve() else ""
    return out


def _check_chosen(
    topics: dict[str, str], streams: Sequence[NativeStream], other: Sequence[str], sources: str
) -> None:
    """Every chosen topic must be a stream of its role in some input."""
    for role, value in topics.items():
        file, topic = split_choice(value)
        if any(_plays(s, role) and s.origin.topic == topic for s in streams):
            continue
        where = file or sources
        listed = [f"{x.origin.source}:{x.origin.topic} ({x.origin.msgtype})" for x in streams]
        listed += other
        raise TopicError(
            f"{ROLE_OPTION[role]} {value}: no {role} stream on topic {topic} in {where}; "
            f"the topics there are: {'; '.join(listed) or 'none'}"
        )


def load_recording(
    paths: Sequence[Path | str],
    cfg: Config | None = None,
    msg_dirs: Sequence[Path | str] = (),
    topics: dict[str, str] | None = None,
    require: Sequence[str] = ("imu", "gps"),
    *,
    check_topics: bool = True,
) -> Recording:
    """Read one drive from one or more files.

    Args:
        paths: bag files, rosbag2 folders and/or CSV files of the same drive.
        cfg: configuration (defaults when None).
        msg_dirs: folders with ``<pkg>/msg/*.msg`` for ROS2 sqlite3 bags without definitions.
        topics: ``{"imu"|"mag"|"gps": topic}`` to choose among several candidates; a topic
            may be ``FILE:TOPIC`` (see the module docstring).
        require: roles that must be found.
        check_topics: False leaves out the check that every chosen topic was found, and a
            file where the choices leave no stream gives a recording without series (for a
            caller that reads the inputs one by one and checks them all at the end).

    Raises:
        GnssInsError subclasses for every expected problem (see :mod:`gnss_ins.errors`).
    """
    if not paths:
        raise InputError("no input given; pass one or more bag or CSV files")
    cfg = cfg or Config()
    _refuse_repeats(paths)
    dirs = [Path(d) for d in msg_dirs]
    streams: list[NativeStream] = []
    other: list[str] = []
    chosen = topics or {}
    for p in paths:
        mine = _topics_for(p, paths, chosen)
        s, o = read_streams(Path(p), dirs, mine)
        for stream in s:
            skip = [r for r, t in mine.items() if t == "" and _plays(stream, r)]
            if skip and not (isinstance(stream, NativeImu) and "imu" not in skip):
                o.append(f"{stream.origin.topic} ({stream.origin.msgtype}, {skip[0]} not chosen)")
            else:
                streams.append(stream)
        other.extend(f"{p}:{t}" for t in o)
    if check_topics:
        _check_chosen(chosen, streams, other, ", ".join(str(p) for p in paths))
    return assemble(
        streams, cfg, [str(p) for p in paths], other, require, allow_empty=not check_topics
    )
