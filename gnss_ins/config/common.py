"""Configuration: TOML files loaded into frozen dataclasses.

``configs/default.toml`` mirrors the defaults below (a test keeps them equal). A user file
may set any subset of keys; unknown sections or keys and values of the wrong type or out
of range are :class:`~gnss_ins.errors.ConfigError`\\ s naming the file and the key.

Every number of every config (this module's, and the baseline's, smoother's and simulator's
built with :func:`dataclass_from_dict`) must be finite: TOML's ``nan`` and ``inf`` are refused
for all of them. Numbers are non-negative unless the field's metadata says ``signed`` or
gives its own ``min``; ``max`` bounds from above, ``positive`` refuses 0.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from gnss_ins.errors import ConfigError

T = TypeVar("T")

CHOICES: dict[str, tuple[str, ...]] = {
    "read.time_base": ("auto", "header", "receive"),
    "read.time_order": ("error", "sort"),
    "read.mag_unit": ("auto", "gauss", "tesla"),
    "read.imu_frame": ("auto", "frd", "flu"),
    "read.imu_glitches": ("drop", "keep"),
}


POSITIVE: dict[str, Any] = {"positive": True}
"""Field metadata: a number that must be greater than zero."""
FRACTION: dict[str, Any] = {"max": 1.0}
"""Field metadata: a fraction, 0 to 1."""


@dataclass(frozen=True)
class ReadConfig:
    """How recordings are read and what the reader may decide on its own."""

    time_base: str = "auto"  # "header" stamps, bag "receive" time, or decide ("auto")
    # header stamps further than this from receive: not used
    max_header_offset_s: float = field(default=2.0, metadata=POSITIVE)
    time_order: str = "error"  # backwards stamps: "error", or "sort" (counted)
    mag_unit: str = "auto"  # magnetometer unit in the file: decide, or force
    imu_frame: str = "auto"  # IMU axes in the file: decide from gravity, or force
    # more bad raw lines than this fraction: error
    max_bad_checksum_fraction: float = field(default=0.05, metadata=FRACTION)
    # more raw/decoded disagreements than this fraction: error
    max_raw_mismatch_fraction: float = field(default=0.05, metadata=FRACTION)
    # a gap is a step longer than this many median periods
    gap_factor: float = field(default=2.5, metadata={"min": 1.0})
    # one-sample IMU jumps of many g between agreeing neighbours (gnss_ins.glitches):
    # "drop" them (counted), or "keep" them (counted as kept)
    imu_glitches: str = "drop"


@dataclass(frozen=True)
class StationaryConfig:
    """Detection of intervals at rest (for biases and the gravity check)."""

    window_s: float = field(default=1.0, metadata=POSITIVE)
    # mean |gyro| in the window below this
    gyro_max_radps: float = field(default=0.02, metadata=POSITIVE)
    # std of |accel| in the window below this
    accel_std_max_mps2: float = field(default=0.15, metadata=POSITIVE)
    min_duration_s: float = 2.0


@dataclass(frozen=True)
class Config:
    """The whole configuration."""

    read: ReadConfig = field(default_factory=ReadConfig)
    stationary: StationaryConfig = field(default_factory=StationaryConfig)


def _number(path: str, key: str, value: Any, meta: Mapping[str, Any]) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{path}: {key} = {value!r} must be a number")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{path}: {key} = {number!r} must be a finite number")
    if meta.get("positive") and number <= 0:
        raise ConfigError(f"{path}: {key} = {number!r} must be greater than 0")
    # Numbers are non-negative unless the field says ``signed`` or gives its own ``min``.
    lo = meta["min"] if "min" in meta else (None if meta.get("signed") else 0.0)
    if lo is not None and number < lo:
        raise ConfigError(f"{path}: {key} = {number!r} must be at least {lo}")
    hi = meta.get("max")
    if hi is not None and number > hi:
        raise ConfigError(f"{path}: {key} = {number!r} must be at most {hi}")
    return number


def _coerce(path: str, key: str, value: Any, typ: Any, meta: Mapping[str, Any]) -> Any:
    """Check one TOML value against the dataclass field's type and metadata."""
    origin = get_origin(typ)
    if origin is tuple:
        args = get_args(typ)
        if not isinstance(value, list):
            raise ConfigError(f"{path}: {key} = {value!r} must be an array")
        if args[-1] is not Ellipsis and len(value) != len(args):
            raise ConfigError(f"{path}: {key} must have {len(args)} elements, got {len(value)}")
        inner = args[0]
        return tuple(_coerce(path, f"{key}[{i}]", v, inner, meta) for i, v in enumerate(value))
    if typ is float:
        return _number(path, key, value, meta)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: {key} = {value!r} must be an integer")
        _number(path, key, value, meta)
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: {key} = {value!r} must be true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: {key} = {value!r} must be a string")
        choices = meta.get("choices") or CHOICES.get(key)
        if choices and value not in choices:
            raise ConfigError(f"{path}: {key} = {value!r} must be one of {', '.join(choices)}")
        return value
    raise ConfigError(f"{path}: {key} has an unsupported type {typ}")  # pragma: no cover


def dataclass_from_dict(cls: type[T], data: Mapping[str, Any], path: str, prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a TOML table, validating every key.

    Fields that are dataclasses are TOML sections (nested to any depth); tuples are arrays;
    field metadata may give ``min``/``max``, ``signed`` (negative numbers allowed) and
    ``choices``. Unknown keys and bad values raise :class:`ConfigError` naming the file and
    the dotted key.
    """
    hints = get_type_hints(cls)
    meta = {f.name: f.metadata for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in hints:
            where = f"section [{prefix[:-1]}]" if prefix else "the top level"
            kind = "section" if isinstance(value, dict) else "key"
            raise ConfigError(
                f"{path}: unknown {kind} {dotted} in {where}; known: {', '.join(hints)}"
            )
        typ = hints[key]
        if isinstance(typ, type) and dataclasses.is_dataclass(typ):
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: [{dotted}] must be a table, got {value!r}")
            values[key] = dataclass_from_dict(typ, value, path, f"{dotted}.")
        else:
            values[key] = _coerce(path, dotted, value, typ, meta[key])
    return cls(**values)


def config_from_dict(data: dict[str, Any], path: str = "<config>") -> Config:
    """Build a :class:`Config` from a parsed TOML table, validating every key."""
    return dataclass_from_dict(Config, data, path)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax problems into :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(
            f"{p}: cannot read config file ({err.strerror}); check the path"
        ) from None
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{p}: not a text file (byte {err.start} is not UTF-8); give a TOML config file"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML ({err}); fix the syntax") from None


def load_config(path: str | Path | None) -> Config:
    """Load a TOML config file (None: the built-in defaults)."""
    if path is None:
        return Config()
    return config_from_dict(read_toml(path), str(path))


def config_to_dict(cfg: Config) -> dict[str, Any]:
    """The resolved config as plain data (written next to every result)."""
    return dataclasses.asdict(cfg)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (inside an array)
        items = (f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{ " + ", ".join(items) + " }"
    return repr(value)


def config_to_toml(cfg: Any) -> str:
    """A frozen config dataclass (nested sections allowed) as TOML text."""
    return dict_to_toml(dataclasses.asdict(cfg))


def dict_to_toml(data: Mapping[str, Any]) -> str:
    """Plain data (nested dicts are sections; None values are left out) as TOML text."""
    lines: list[str] = []

    def emit(table: Mapping[str, Any], name: str) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and v is not None}
        if name:
            lines.append(f"[{name}]")
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in scalars.items())
        lines.append("")
        for k, v in table.items():
            if isinstance(v, dict):
                emit(v, f"{name}.{_toml_key(k)}" if name else _toml_key(k))

    emit(data, "")
    return "\n".join(lines).lstrip("\n")


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else _toml_value(key)
