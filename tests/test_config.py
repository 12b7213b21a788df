"""Config: the shipped default file equals the built-in defaults; bad files fail clearly."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnss_ins.config import Config, config_to_toml, load_config
from gnss_ins.errors import ConfigError

DEFAULT = Path(__file__).resolve().parents[1] / "configs" / "default.toml"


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
        ("[read]\ngap_factor = -1\n", r"read\.gap_factor = -1\.0 must be at least 0"),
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
