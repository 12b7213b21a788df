"""The noise groups' one list: the README's table, the config's σ fields, the shipped TOML,
``tune``'s parameters, ``--noise auto``'s keys and the row builders agree."""

from __future__ import annotations

import importlib
import tomllib
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path

import numpy as np

from gnss_ins.config.smoother import GnssFactorConfig, SmootherConfig, config_value, span
from gnss_ins.smoother.groups import (
    CORRELATION_TIME,
    GROUP_KEYS,
    NOISE_GROUPS,
    NOISE_TAG,
    OTHER_ROWS,
    markdown_table,
    row_sigma,
    tagged_keys,
)
from gnss_ins.smoother.noise_auto import GROUPS
from gnss_ins.smoother.redundancy import GROUPS as ROW_LABELS
from gnss_ins.tune.space import LEVEL, PARAMETERS

ROOT = Path(__file__).resolve().parents[2]


# σ-like config values that are no noise group's: priors, thresholds, bounds, switches, and
# the rest factor's σ (scaled by ``tune``'s level only). A new σ is either tagged with its
# part (``span(..., noise="part")``) or named here.
NOT_A_GROUP_SIGMA = {
    "imu.integration_sigma",
    "imu.accel_scale_prior_sigma",
    "gnss.reject_sigma",
    "gnss.arm_prior_sigma_m",
    "gnss.latency_prior_sigma_s",
    "nhc.x_c_prior_sigma_m",
    "nhc.pitch_centre_prior_sigma_m",
    "nhc.mount_prior_sigma_deg",
    "nhc.rear_slip_prior_sigma_s",
    "mag.hard_iron_prior_sigma_t",
    "mag.soft_iron_prior_sigma",
    "mag.soft_iron_scale_prior_sigma",
    "mag.sigma_from_calibration",
    "zupt.sigma_mps",
    "solver.first_pose_prior_sigma_rad",
    "solver.first_pose_prior_sigma_m",
    "noise.correlation_time_min_s",
    "noise.correlation_time_max_s",
}


def test_the_readme_shows_the_groups_table() -> None:
    table = markdown_table()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert table in readme, f"README.md's noise groups table should read:\n{table}"


def test_every_sigma_field_of_the_config_is_tagged_or_named_not_a_group_sigma() -> None:
    cfg = SmootherConfig()
    sigma_like = set()
    for sec in fields(cfg):
        section = getattr(cfg, sec.name)
        if is_dataclass(section):
            for f in fields(section):
                if any(w in f.name for w in ("sigma", "density", "walk", "correlation_time")):
                    sigma_like.add(f"{sec.name}.{f.name}")
    tagged = {k for keys in tagged_keys().values() for k in keys}
    assert sigma_like - NOT_A_GROUP_SIGMA == tagged
    assert not tagged & NOT_A_GROUP_SIGMA
    # every tag names a part of the registry, and every part has its σ
    parts = [p for g in NOISE_GROUPS for p in g.parts] + [CORRELATION_TIME]
    assert sorted(tagged_keys()) == sorted(p.name for p in parts)
    assert all(p.keys for p in parts)


def test_a_new_tagged_field_joins_its_part() -> None:
    """Adding a σ: its field, tagged with its part, is all the registry needs."""

    @dataclass(frozen=True)
    class MoreGnss(GnssFactorConfig):
        sigma_float_h_m: float = field(default=2.0, metadata=span(1e-3, 1e3, noise="gnss_white"))

    cfg = replace(SmootherConfig(), gnss=MoreGnss())
    keys = tagged_keys(cfg)["gnss_white"]
    assert keys == ("gnss.sigma_h_m", "gnss.sigma_v_m", "gnss.sigma_float_h_m")
    assert MoreGnss.__dataclass_fields__["sigma_float_h_m"].metadata[NOISE_TAG] == "gnss_white"


def test_row_keys_whiten_the_rows_and_builders_exist() -> None:
    cfg = SmootherConfig()
    g = cfg.gnss
    assert row_sigma(cfg, "gnss").tolist() == [g.sigma_h_m, g.sigma_h_m, g.sigma_v_m]
    assert row_sigma(cfg, "nhc").tolist() == [cfg.nhc.sigma_lateral_mps, cfg.nhc.sigma_vertical_mps]
    gm = [g.correlated_sigma_h_m, g.correlated_sigma_h_m, g.correlated_sigma_v_m]
    assert np.array_equal(row_sigma(cfg, "gnss_gm"), gm)
    for group in NOISE_GROUPS:
        assert set(group.row_keys) <= set(group.keys), group.name
        module, _, name = group.built_by.partition(":")
        assert callable(getattr(importlib.import_module(module), name)), group.built_by


def test_every_key_is_a_config_sigma_written_in_the_shipped_toml() -> None:
    keys = [k for g in NOISE_GROUPS for k in g.keys] + list(CORRELATION_TIME.keys)
    assert len(keys) == len(set(keys))  # a σ belongs to one group
    toml = tomllib.loads((ROOT / "configs" / "smoother.toml").read_text(encoding="utf-8"))
    for key in keys:
        section, leaf = key.split(".")
        assert leaf in toml[section], key  # the shipped file writes every one
        assert config_value(SmootherConfig(), key) > 0.0


def test_auto_tune_and_the_row_labels_read_the_one_list() -> None:
    assert GROUPS == tuple(GROUP_KEYS) == tuple(g.name for g in NOISE_GROUPS)
    assert sorted(ROW_LABELS) == sorted((*GROUPS, *OTHER_ROWS))
    tuned = {p.name: p.keys for p in PARAMETERS}
    for g in NOISE_GROUPS:
        assert [k for part in g.parts for k in tuned[part.name]] == list(g.keys)
    assert tuned[CORRELATION_TIME.name] == CORRELATION_TIME.keys
    assert set(LEVEL.keys) == {k for g in NOISE_GROUPS for k in g.keys} | {"zupt.sigma_mps"}
