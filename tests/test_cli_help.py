"""``--help`` of every command: workflow order, every argument described, the same
placeholder for the same thing everywhere, defaults shown, and ``--quiet`` on every command
that takes more than a few seconds."""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import pytest

from gnss_ins.cli import build_parser, main

WORKFLOW = [
    "inspect",
    "calibrate",
    "baseline",
    "smooth",
    "eval",
    "study",
    "tune",
    "export",
    "simulate",
    "allan",
    "record",
    "replay",
    "demo",
]
SLOW = (
    "calibrate",
    "baseline",
    "smooth",
    "export",
    "simulate",
    "allan",
    "demo",
)  # seconds to minutes (study: its kinds have --quiet, tested below)

# One placeholder per thing, whatever the command.
PLACEHOLDER = {
    "--calib": "CALIB_JSON",
    "--calib-from": "CIRCLES_FILE",
    "--truth": "TRUTH_CSV",
    "--config": "TOML",
    "--msg-dir": "DIR",
    "--plots": "DIR",
    "--gps-outage": "START_S:DURATION_S",
    "--replay": "RECORDING",
    "--figure-dpi": "DPI",
    "--duration": "S",
    "--speed": "FACTOR",
}
# `-o` names what the command writes: the same thing has the same name.
OUTPUT = {
    "calibrate": "CALIB_JSON",
    "baseline": "RUN_FOLDER",
    "smooth": "RUN_FOLDER",
    "simulate": "SIM_FOLDER",
    "record": "BAG",
    "export": "EXPORT_FILE",
    "allan": "NOISE_TOML",
    "demo": "DEMO_FOLDER",
    "study": "STUDY_FOLDER",
    "tune": "TUNED_TOML",
}
POSITIONAL = {
    "inspect": "RECORDING",
    "calibrate": "CIRCLES_FILE",
    "baseline": "DRIVE_FILE",
    "smooth": "DRIVE_FILE",
    "eval": "RUN_FOLDER",
    "export": "RUN_FOLDER",
    "replay": "RECORDING",
    "allan": "STATIONARY_FILE",
    "study": "KIND",
    "tune": "DRIVE_FILE",
}


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _study_kinds() -> dict[str, argparse.ArgumentParser]:
    p = _commands()["study"]
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(p: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in p._actions if not isinstance(a, argparse._HelpAction)]


def test_commands_are_listed_in_workflow_order() -> None:
    assert list(_commands()) == WORKFLOW
    text = build_parser().format_help()
    positions = [text.index(f"\n    {name}") for name in WORKFLOW]
    assert positions == sorted(positions)


@pytest.mark.parametrize("name", WORKFLOW)
def test_every_argument_is_described_and_named_as_elsewhere(name: str) -> None:
    p = _commands()[name]
    assert p.description, f"{name}: no description"
    for a in _options(p):
        what = a.option_strings or [a.dest]
        assert a.help and len(a.help) > 8, f"{name} {what}: no help"
        if not a.option_strings:
            assert a.metavar == POSITIONAL[name], (name, a.dest, a.metavar)
            continue
        if "-o" in a.option_strings:
            assert a.metavar == OUTPUT[name], (name, a.metavar)
        for flag in a.option_strings:
            if flag in PLACEHOLDER:
                assert a.metavar == PLACEHOLDER[flag], (name, flag, a.metavar)


@pytest.mark.parametrize("name", WORKFLOW)
def test_defaults_are_shown(name: str) -> None:
    p = _commands()[name]
    text = " ".join(p.format_help().split())
    for a in _options(p):
        default = a.default
        if default in (None, False, [], argparse.SUPPRESS) or not a.option_strings:
            continue
        shown = f"{default:g}" if isinstance(default, float) else str(default)
        assert (
            f"default: {default})" in text
            or f"default {shown}" in text
            or ("(default)" in (a.help or ""))
        ), (name, a.option_strings, default)


# Placeholders shared by several options, each for one kind of thing; any other is unique.
SHARED = {
    "CALIB_JSON": {"--calib", "--output"},  # calibrate writes what baseline / smooth read
    "DIR": {"--msg-dir", "--plots", "--recover", "--report"},  # a folder
    "TOPIC": {"--imu-topic", "--mag-topic", "--gps-topic"},
    "PORT": {"--imu", "--gps"},  # a serial port
    "PATH": {"--imu-link", "--gps-link"},  # a symlink to create
    "BAUD": {"--imu-baud", "--gps-baud", "--imu-set-baud"},
    "HZ": {"--rate", "--imu-rate"},  # a rate
    "NOISE_TOML": {"--output", "--imu-noise"},  # allan writes what tune reads
}


def test_a_placeholder_means_one_thing() -> None:
    flags: dict[str, set[str]] = defaultdict(set)
    for p in _commands().values():
        for a in _options(p):
            if a.option_strings and isinstance(a.metavar, str):
                flags[a.metavar].add(a.option_strings[-1])
    shared = {m: f for m, f in flags.items() if len(f) > 1}
    assert shared == SHARED


@pytest.mark.parametrize("name", SLOW)
def test_slow_commands_have_quiet(name: str) -> None:
    flags = {f for a in _options(_commands()[name]) for f in a.option_strings}
    assert "--quiet" in flags


def test_help_exits_cleanly(capsys: pytest.CaptureFixture[str]) -> None:
    for name in WORKFLOW:
        with pytest.raises(SystemExit) as done:
            main([name, "--help"])
        assert done.value.code == 0
        assert capsys.readouterr().out.startswith(f"usage: gnss-ins {name}")


def test_progress_on_stderr_unless_quiet(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["simulate", "--scenario", "city", "--duration", "20", "-o"]
    assert main([*args, str(tmp_path / "a")]) == 0
    out, err = capsys.readouterr()
    assert "s] simulating 20 s of city" in err and "s] writing " in err
    assert "simulated city drive: 20 s" in out and "wrote drive.bag, truth.csv" in out
    assert main([*args, str(tmp_path / "b"), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "simulated city drive" in out


STUDY_POSITIONAL = {"files": "DRIVE_FILE", "grid": "GRID_TOML"}


@pytest.mark.parametrize("kind", ["outage", "montecarlo", "sweep"])
def test_study_kinds_follow_the_same_rules(kind: str) -> None:
    """``study outage|montecarlo|sweep``: described, named as elsewhere, defaults, --quiet."""
    p = _study_kinds()[kind]
    assert p.description
    text = " ".join(p.format_help().split())
    for a in _options(p):
        assert a.help and len(a.help) > 8, (kind, a.dest)
        if not a.option_strings:
            assert a.metavar == STUDY_POSITIONAL[a.dest], (kind, a.dest, a.metavar)
            continue
        if "-o" in a.option_strings:
            assert a.metavar == OUTPUT["study"]
        for flag in a.option_strings:
            if flag in PLACEHOLDER:
                assert a.metavar == PLACEHOLDER[flag], (kind, flag, a.metavar)
        if a.default not in (None, False, [], argparse.SUPPRESS):
            shown = f"{a.default:g}" if isinstance(a.default, float) else str(a.default)
            assert f"default: {shown})" in text or f"default: {a.default})" in text, (kind, a.dest)
    assert "--quiet" in {f for a in _options(p) for f in a.option_strings}
