"""The noise groups' one list: the README's table, the config and the shipped TOML agree."""

from __future__ import annotations

import tomllib
from pathlib import Path

from gnss_ins.config.smoother import SmootherConfig, config_value
from gnss_ins.smoother.groups import (
    CORRELATION_TIME,
    GROUP_KEYS,
    NOISE_GROUPS,
    OTHER_ROWS,
    markdown_table,
)
from gnss_ins.smoother.noise_auto import GROUPS
from gnss_ins.smoother.redundancy import GROUPS as ROW_LABELS
from gnss_ins.tune.space import LEVEL, PARAMETERS

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_shows_the_groups_table() -> None:
    assert markdown_table() in (ROOT / "README.md").read_text(encoding="utf-8")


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
