"""What a study runs: plain-data run specifications, their ids, and how they are laid out.

A :class:`RunSpec` is everything one run needs (the drive or how to simulate it, the
outage windows, the smoother and baseline configs, the calibration, the seed), as frozen
dataclasses and tuples: it pickles to any worker, local or on a Dask cluster, and the
task (:func:`gnss_ins.study.tasks.run_task`) is a plain function of it. Its ``run_id`` is
a hash of that content, so a repeated command finds the runs it has already done.

Outage windows are placed without randomness: for each drive, ``n`` window centres at the
quantiles (j + ½)/n of the drive's *moving* time (GNSS speed above 2 m/s), each duration
centred on the same points (so the error-vs-duration curve compares like with like),
clipped to keep the alignment margin of fixes on both sides.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.config.common import Config, config_to_toml, dataclass_from_dict
from gnss_ins.config.sim import SimConfig
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.errors import ConfigError, InputError
from gnss_ins.eval.withheld import MARGIN_S
from gnss_ins.recording import Recording

T = TypeVar("T")
Value = str | float | int | bool

MOVING_MPS = 2.0  # GNSS speed above which the car counts as moving (window placement)
EDGE_S = MARGIN_S + 5.0  # fixes kept before and after every window (alignment + settling)


@dataclass(frozen=True)
class DriveSpec:
    """How a worker obtains a drive: files to read (real or simulated), or a simulation."""

    paths: tuple[str, ...] = ()
    read: Config = dataclasses.field(default_factory=Config)
    msg_dirs: tuple[str, ...] = ()
    topics: tuple[tuple[str, str], ...] = ()
    truth: str | None = None  # truth.csv of a simulated drive's files
    sim: SimConfig | None = None  # simulate this drive instead (Monte-Carlo)

    @property
    def label(self) -> str:
        if self.sim is not None:
            return f"sim:{self.sim.scenario.kind}"
        return ";".join(self.paths)


@dataclass(frozen=True)
class RunSpec:
    """One run: both estimators on one drive with one set of parameters."""

    index: int  # position in the study (results.csv is sorted by it)
    kind: str  # outage | montecarlo | sweep
    drive: DriveSpec
    params: tuple[tuple[str, Value], ...]  # the run's own columns (duration_s, window, ...)
    seed: int | None
    outages: tuple[tuple[float, float], ...]  # (start_s, duration_s) from the first message
    smoother: SmootherConfig
    baseline: BaselineConfig
    calibration: MagCalibration | None
    estimators: tuple[str, ...] = ("smoother", "baseline")

    @property
    def run_id(self) -> str:
        return run_id(self)


def run_id(spec: RunSpec) -> str:
    """A stable hash of everything that decides the run's result (not its index)."""
    d = spec.drive
    content = {
        "kind": spec.kind,
        "paths": d.paths,
        "read": config_to_toml(d.read),
        "msg_dirs": d.msg_dirs,
        "topics": d.topics,
        "truth": d.truth,
        "sim": config_to_toml(d.sim) if d.sim is not None else None,
        "params": spec.params,
        "seed": spec.seed,
        "outages": spec.outages,
        "smoother": config_to_toml(spec.smoother),
        "baseline": config_to_toml(spec.baseline),
        "calibration": spec.calibration.to_dict() if spec.calibration is not None else None,
        "estimators": spec.estimators,
    }
    text = json.dumps(content, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def with_overrides(cfg: T, changes: Mapping[str, Any], where: str) -> T:
    """``cfg`` (a frozen config dataclass) with dotted keys set, validated like a file."""
    if not changes:
        return cfg
    data = tomllib.loads(config_to_toml(cfg))
    for dotted, value in changes.items():
        *path, leaf = dotted.split(".")
        table = data
        for part in path:
            sub = table.get(part)
            if not isinstance(sub, dict):
                raise ConfigError(f"{where}: {dotted}: no section [{part}] in the config")
            table = sub
        if leaf not in table:
            raise ConfigError(
                f"{where}: unknown key {dotted}; known here: {', '.join(sorted(table))}"
            )
        table[leaf] = value
    return dataclass_from_dict(type(cfg), data, where)


def parse_value(text: str) -> Value:
    """A command-line value: a TOML scalar (number, true/false, "string") or a bare string."""
    try:
        v = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    if isinstance(v, str | float | int | bool):
        return v
    raise ConfigError(f"{text!r}: expected a single number, true/false or a string")


def parse_vary(items: Sequence[str]) -> dict[str, list[Value]]:
    """``KEY=V1,V2,...`` options into {key: values}."""
    out: dict[str, list[Value]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key or not values:
            raise ConfigError(f"--vary {item!r}: expected KEY=V1,V2,..., e.g. gnss.rate_hz=1,5")
        out[key.strip()] = [parse_value(v.strip()) for v in values.split(",")]
    return out


def read_grid(path: str) -> dict[str, list[Value]]:
    """A sweep's GRID.toml: dotted smoother keys (or nested tables) with lists of values."""
    from gnss_ins.config.common import read_toml

    data = read_toml(path)
    out: dict[str, list[Value]] = {}

    def walk(table: Mapping[str, Any], prefix: str) -> None:
        for key, value in table.items():
            dotted = f"{prefix}{key}"
            if isinstance(value, dict):
                walk(value, f"{dotted}.")
            elif isinstance(value, list) and value:
                out[dotted] = value
            else:
                raise ConfigError(
                    f"{path}: {dotted} = {value!r} must be a non-empty list of values to sweep"
                )

    walk(data, "")
    if not out:
        raise ConfigError(
            f"{path}: no values to sweep; write e.g. nhc.sigma_lateral_mps = [0.1, 0.2]"
        )
    return out


def grid_points(grid: Mapping[str, Sequence[Value]]) -> list[dict[str, Value]]:
    """The cartesian product of a grid, in a fixed order (keys as given, values as listed)."""
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())]


def first_message_ns(rec: Recording) -> int:
    """The first message of any stream: outage windows count from here."""
    firsts = [int(s.stamp_ns[0]) for s in (rec.imu, rec.gnss, rec.mag) if s is not None and len(s)]
    if not firsts:
        raise InputError("the recording has no IMU, magnetometer or GNSS samples")
    return min(firsts)


def _fix_speeds(rec: Recording) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(t_s since the first message, GNSS speed m/s) of the fixes with a position."""
    g = rec.gnss
    if g is None or len(g) < 2:
        return np.zeros(0), np.zeros(0)
    from gnss_ins.geo import LocalFrame

    ok = np.isfinite(g.lat_deg) & np.isfinite(g.lon_deg)
    t = (g.stamp_ns[ok] - first_message_ns(rec)) / 1e9
    if t.size < 2:
        return t, np.zeros(t.size)
    frame = LocalFrame(float(g.lat_deg[ok][0]), float(g.lon_deg[ok][0]), 0.0)
    en = frame.to_enu(g.lat_deg[ok], g.lon_deg[ok], np.zeros(int(ok.sum())))[:, :2]
    return t, np.hypot(*np.gradient(en, t, axis=0).T)


def moving_speed_mps(rec: Recording) -> float:
    """The median GNSS speed while moving (faster than :data:`MOVING_MPS`); nan if never."""
    _, speed = _fix_speeds(rec)
    moving = speed[speed > MOVING_MPS]
    return float(np.median(moving)) if moving.size else float("nan")


def place_windows(
    rec: Recording, durations_s: Sequence[float], n: int, label: str
) -> list[tuple[int, float, float]]:
    """(window, start_s, duration_s) for every duration at ``n`` places (module docstring)."""
    g = rec.gnss
    if g is None or len(g) < 10:
        raise InputError(f"{label}: an outage study needs a drive with GNSS fixes")
    t, speed = _fix_speeds(rec)
    moving_dt = np.where(speed[:-1] > MOVING_MPS, np.diff(t), 0.0)
    moving = np.concatenate([[0.0], np.cumsum(moving_dt)])
    if moving[-1] <= 0.0:
        raise InputError(f"{label}: the car never moves faster than {MOVING_MPS} m/s")
    lo, hi = float(t[0]) + EDGE_S, float(t[-1]) - EDGE_S
    longest = max(durations_s)
    if hi - lo < longest:
        raise ConfigError(
            f"{label}: the drive's {t[-1] - t[0]:.0f} s of fixes cannot hold a {longest:g} s "
            f"outage with {EDGE_S:g} s of fixes on both sides; choose shorter --durations"
        )
    out = []
    for j in range(n):
        centre = float(np.interp((j + 0.5) / n * moving[-1], moving, t))
        for d in durations_s:
            start = min(max(centre - d / 2.0, lo), hi - d)
            out.append((j, round(start, 1), float(d)))
    return out


def parse_durations(text: str) -> list[float]:
    try:
        out = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"--durations {text!r}: expected seconds, e.g. 10,30,60") from None
    if not out or any(d <= 0 for d in out):
        raise ConfigError(f"--durations {text!r}: give positive seconds, e.g. 10,30,60")
    return out
