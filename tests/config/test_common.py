"""Config: the shipped default file equals the built-in defaults; bad files fail clearly."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnss_ins.config.common import Config, config_to_toml, load_config
from gnss_ins.errors import ConfigError

DEFAULT = Path(__file__).resolve().parents[2] / "configs" / "default.toml"


def test_default_file_equals_builtin_defaults() -> None:
    assert load_config(DEFAULT) == Config()
    assert load_config(None) == Config()


def test_round_trip_through_toml(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(config_to_toml(Config()))
    assert load_config(f) == Config()


def test_partial_file_overrides(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('[read]\ntime_order = "sort"\nmax_header_offset_s = 5\n')
    cfg = load_config(f)
    assert cfg.read.time_order == "sort" and cfg.read.max_header_offset_s == 5.0
    assert cfg.stationary == Config().stationary


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[reed]\nx = 1\n", r"c\.toml: unknown section reed in the top level"),
        (
            "[read]\ntime_ordr = 'sort'\n",
            r"c\.toml: unknown key read\.time_ordr in section \[read\]",
        ),
        ("[read]\ntime_order = 'later'\n", r"read\.time_order = 'later' must be one of error"),
        ("[read]\ngap_factor = 'big'\n", r"read\.gap_factor = 'big' must be a number"),
        ("[stationary]\nmin_duration_s = -1\n", r"min_duration_s = -1\.0 must be at least 0"),
        ("[read]\ngap_factor = true\n", r"must be a number"),
        ("read = 3\n", r"\[read\] must be a table"),
        ("[read\n", r"not valid TOML"),
    ],
)
def test_bad_files(tmp_path: Path, text: str, match: str) -> None:
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(f)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.toml: cannot read config file"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[read]\nmax_header_offset_s = nan", r"read\.max_header_offset_s = nan must be a finite"),
        ("[read]\nmax_header_offset_s = inf", r"read\.max_header_offset_s = inf must be a finite"),
        ("[read]\nmax_header_offset_s = 0.0", r"read\.max_header_offset_s = 0\.0 must be greater"),
        (
            "[read]\nmax_bad_checksum_fraction = 2.0",
            r"max_bad_checksum_fraction = 2\.0 .*at most 1",
        ),
        (
            "[read]\nmax_raw_mismatch_fraction = 1.5",
            r"max_raw_mismatch_fraction = 1\.5 .*at most 1",
        ),
        ("[read]\ngap_factor = 0.5", r"read\.gap_factor = 0\.5 must be at least 1"),
        ("[stationary]\nwindow_s = 0", r"stationary\.window_s = 0\.0 must be greater than 0"),
        ("[stationary]\nmin_duration_s = -inf", r"min_duration_s = -inf must be a finite"),
    ],
)
def test_read_values_out_of_range(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text + "\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=match):
        load_config(path)


def test_nan_and_inf_refused_in_every_config() -> None:
    """The rule lives in the one validator every config (reader, baseline, smoother, sim) uses."""
    from gnss_ins.config.baseline import BaselineConfig
    from gnss_ins.config.common import dataclass_from_dict
    from gnss_ins.config.sim import SimConfig
    from gnss_ins.config.smoother import SmootherConfig

    for cls in (Config, BaselineConfig, SmootherConfig, SimConfig):
        for section, key in _float_keys(cls):
            for bad in (float("nan"), float("inf"), float("-inf")):
                data = {section: {key: bad}} if section else {key: bad}
                with pytest.raises(ConfigError, match=f"{key} = .* must be a finite number"):
                    dataclass_from_dict(cls, data, "x.toml")


def _float_keys(cls: type) -> list[tuple[str, str]]:
    """(section, key) of every float field one level down (sections) or at the top."""
    import dataclasses
    from typing import get_type_hints

    out: list[tuple[str, str]] = []
    for name, typ in get_type_hints(cls).items():
        if dataclasses.is_dataclass(typ):
            out += [(name, k) for k, t in get_type_hints(typ).items() if t is float]
        elif typ is float:
            out.append(("", name))
    assert out
    return out


def test_toml_with_non_utf8_bytes(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_bytes(b"[read]\n# caf\xe9\ngap_factor = 3.0\n")
    with pytest.raises(ConfigError, match=r"c\.toml: not a text file \(byte 12 is not UTF-8\)"):
        load_config(path)
