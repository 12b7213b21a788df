"""Configuration: TOML files loaded into frozen dataclasses.

``configs/default.toml`` mirrors the defaults below (a test keeps them equal). A user file
may set any subset of keys; unknown sections or keys and values of the wrong type or out
of range are :class:`~gnss_ins.errors.ConfigError`\\ s naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

from gnss_ins.errors import ConfigError

CHOICES: dict[str, tuple[str, ...]] = {
    "read.time_base": ("auto", "header", "receive"),
    "read.time_order": ("error", "sort"),
    "read.mag_unit": ("auto", "gauss", "tesla"),
    "read.imu_frame": ("auto", "frd", "flu"),
}


@dataclass(frozen=True)
class ReadConfig:
    """How recordings are read and what the reader may decide on its own."""

    time_base: str = "auto"  # "header" stamps, bag "receive" time, or decide ("auto")
    max_header_offset_s: float = 2.0  # header stamps further than this from receive: not used
    time_order: str = "error"  # backwards stamps: "error", or "sort" (counted)
    mag_unit: str = "auto"  # magnetometer unit in the file: decide, or force
    imu_frame: str = "auto"  # IMU axes in the file: decide from gravity, or force
    max_bad_checksum_fraction: float = 0.05  # more bad raw lines than this: error
    max_raw_mismatch_fraction: float = 0.05  # more raw/decoded disagreements: error
    gap_factor: float = 2.5  # a gap is a step longer than this many median periods


@dataclass(frozen=True)
class StationaryConfig:
    """Detection of intervals at rest (for biases and the gravity check)."""

    window_s: float = 1.0
    gyro_max_radps: float = 0.02  # mean |gyro| in the window below this
    accel_std_max_mps2: float = 0.15  # std of |accel| in the window below this
    min_duration_s: float = 2.0


@dataclass(frozen=True)
class Config:
    """The whole configuration."""

    read: ReadConfig = field(default_factory=ReadConfig)
    stationary: StationaryConfig = field(default_factory=StationaryConfig)


def _coerce(path: str, key: str, value: Any, typ: Any) -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: {key} = {value!r} must be a number")
        value = float(value)
        if value < 0:
            raise ConfigError(f"{path}: {key} = {value!r} must not be negative")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: {key} = {value!r} must be an integer")
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: {key} = {value!r} must be true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: {key} = {value!r} must be a string")
        if key in CHOICES and value not in CHOICES[key]:
            raise ConfigError(f"{path}: {key} = {value!r} must be one of {', '.join(CHOICES[key])}")
        return value
    raise ConfigError(f"{path}: {key} has an unsupported type {typ}")  # pragma: no cover


def config_from_dict(data: dict[str, Any], path: str = "<config>") -> Config:
    """Build a :class:`Config` from a parsed TOML table, validating every key."""
    sections: dict[str, Any] = {}
    hints = get_type_hints(Config)
    for name, table in data.items():
        if name not in hints:
            known = ", ".join(hints)
            raise ConfigError(f"{path}: unknown section [{name}]; known sections: {known}")
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: [{name}] must be a table, got {table!r}")
        cls = hints[name]
        fields = get_type_hints(cls)
        values = {}
        for key, value in table.items():
            if key not in fields:
                raise ConfigError(
                    f"{path}: unknown key {name}.{key}; known keys: {', '.join(fields)}"
                )
            values[key] = _coerce(path, f"{name}.{key}", value, fields[key])
        sections[name] = cls(**values)
    return Config(**sections)


def load_config(path: str | Path | None) -> Config:
    """Load a TOML config file (None: the built-in defaults)."""
    if path is None:
        return Config()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(
            f"{p}: cannot read config file ({err.strerror}); check the path"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML ({err}); fix the syntax") from None
    return config_from_dict(data, str(p))


def config_to_dict(cfg: Config) -> dict[str, Any]:
    """The resolved config as plain data (written next to every result)."""
    return dataclasses.asdict(cfg)


def config_to_toml(cfg: Config) -> str:
    """The resolved config as TOML text."""
    lines: list[str] = []
    for section, table in config_to_dict(cfg).items():
        lines.append(f"[{section}]")
        for key, value in table.items():
            if isinstance(value, str):
                lines.append(f'{key} = "{value}"')
            elif isinstance(value, bool):
                lines.append(f"{key} = {'true' if value else 'false'}")
            else:
                lines.append(f"{key} = {value!r}")
        lines.append("")
    return "\n".join(lines)
