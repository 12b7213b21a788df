"""configs/baseline.toml equals the built-in defaults; bad files name the file and key."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from gnss_ins.config.baseline import BaselineConfig, load_baseline_config, with_time_order
from gnss_ins.config.common import Config, config_to_toml
from gnss_ins.errors import ConfigError

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_documented_file_equals_the_defaults() -> None:
    assert load_baseline_config(CONFIGS / "baseline.toml") == BaselineConfig()
    assert load_baseline_config(None) == BaselineConfig()


def _keys(table: dict[str, object], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for k, v in table.items():
        out |= _keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k}
    return out


@pytest.mark.parametrize(
    ("name", "cls_path"),
    [
        ("baseline.toml", "gnss_ins.config.baseline.BaselineConfig"),
        ("smoother.toml", "gnss_ins.config.smoother.SmootherConfig"),
    ],
)
def test_documented_files_hold_every_key(name: str, cls_path: str) -> None:
    import importlib
    import tomllib

    module, cls = cls_path.rsplit(".", 1)
    defaults = dataclasses.asdict(getattr(importlib.import_module(module), cls)())
    documented = tomllib.loads((CONFIGS / name).read_text())
    assert _keys(documented) == _keys(defaults)


def test_default_toml_is_a_valid_baseline_config() -> None:
    """Any file valid for inspect is valid here: [read] and [stationary] mean the same."""
    cfg = load_baseline_config(CONFIGS / "default.toml")
    assert cfg.read == Config().read and cfg.stationary == Config().stationary


def test_resolved_config_round_trips(tmp_path: Path) -> None:
    cfg = dataclasses.replace(
        BaselineConfig(),
        yaw=dataclasses.replace(BaselineConfig().yaw, declination="config", declination_deg=-14.0),
    )
    path = tmp_path / "c.toml"
    path.write_text(config_to_toml(cfg))
    assert load_baseline_config(path) == cfg
    assert with_time_order(cfg, "sort").read.time_order == "sort"
    assert with_time_order(cfg, None) is cfg


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[yaw]\nbogus = 1\n", r"unknown key yaw\.bogus"),
        ("[nope]\nx = 1\n", "unknown section nope"),
        ('[yaw]\ndeclination = "guess"\n', "yaw.declination = 'guess' must be one of wmm, config"),
        ("[dynamics]\nlowpass_hz = 0.0\n", r"dynamics\.lowpass_hz = 0\.0 must be at least 0\.01"),
        ('[gps]\nlatency = "later"\n', "must be one of estimate, config"),
        ("[calib]\nmin_coverage = 2.0\n", r"calib\.min_coverage = 2\.0 must be at most 1\.0"),
    ],
    ids=["key", "section", "choice", "min", "latency", "max"],
)
def test_bad_values_name_the_file_and_key(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match) as err:
        load_baseline_config(path)
    assert str(path) in str(err.value)
