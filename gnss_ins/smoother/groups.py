"""The factor kinds' registry: each noise group's rows, who builds them, and its σ.

A group is one kind of factor (:data:`NOISE_GROUPS`): what its rows are, the function that
builds them (``built_by``), the σ that whiten each row (``row_keys``, read by the builders
through :func:`row_sigma`), and its σ in the parts ``tune`` scales together. A σ says which
part it belongs to where it is declared: its config field's metadata
(``span(lo, hi, noise="gnss_white")`` in :mod:`gnss_ins.config.smoother`); the parts'
keys are collected from those fields, in the config's order. ``--noise auto`` scales each
group (:mod:`gnss_ins.smoother.noise_auto`), ``tune`` searches one log-scale per part
(:mod:`gnss_ins.tune.space`), the solve's rows are labelled by group
(:mod:`gnss_ins.smoother.redundancy`), and the README's table (:func:`markdown_table`) is
checked against this one (``tests/smoother/test_groups.py``).

Adding a σ to a group: its config field, tagged with its part (and, if it whitens a row,
its key in the group's ``row_keys``; else its use where the rows are built), and its default
in ``configs/smoother.toml``; the README's table then shows it (the test prints the table).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.smoother import SmootherConfig, config_value

FloatArray = NDArray[np.float64]
NOISE_TAG = "noise"  # the config field metadata's key naming a σ's part


@dataclass(frozen=True)
class Part:
    """σ that ``tune`` scales together (one log-scale parameter of the search)."""

    name: str
    keys: tuple[str, ...]


def tagged_keys(cfg: SmootherConfig | None = None) -> dict[str, tuple[str, ...]]:
    """Every part named in the config's field metadata (:data:`NOISE_TAG`) -> its σ's
    dotted keys (``section.key``), in the config's order."""
    cfg = SmootherConfig() if cfg is None else cfg
    out: dict[str, tuple[str, ...]] = {}
    for sec in fields(cfg):
        section = getattr(cfg, sec.name)
        if not is_dataclass(section):
            continue
        for f in fields(section):
            part = f.metadata.get(NOISE_TAG)
            if part is not None:
                out[part] = (*out.get(part, ()), f"{sec.name}.{f.name}")
    return out


_TAGGED = tagged_keys()


def _part(name: str) -> Part:
    return Part(name, _TAGGED.get(name, ()))


@dataclass(frozen=True)
class NoiseGroup:
    """A kind of factor: its rows, their builder, the σ its rows are whitened by."""

    name: str
    rows: str  # what the rows are
    source: str  # "gtsam": the graph's own factors; "project": the numpy rows (smoother.rows)
    built_by: str  # "module:function" that makes its factors or rows
    parts: tuple[Part, ...]
    # the σ key of each of a factor's rows, in row order, where one σ whitens one row
    # (empty: the σ enter otherwise, see ``rows``)
    row_keys: tuple[str, ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        """Every σ of the group, in the parts' order."""
        return tuple(k for p in self.parts for k in p.keys)


NOISE_GROUPS = (
    NoiseGroup(
        "imu",
        "preintegrated IMU between states, and the bias random walk",
        "gtsam",
        "gnss_ins.factors.imu:imu_residual",  # on GTSAM's preintegration
        (_part("imu_white"), _part("imu_walk")),
    ),
    NoiseGroup(
        "nhc",
        "non-holonomic constraint: the car's lateral and vertical velocity",
        "project",
        "gnss_ins.smoother.rows:evaluate",
        (_part("nhc"),),
        ("nhc.sigma_lateral_mps", "nhc.sigma_vertical_mps"),
    ),
    NoiseGroup(
        "mag",
        "magnetometer heading (its σ, floor, and the calibration's factor)",
        "project",
        "gnss_ins.smoother.rows:evaluate",  # σ from the calibration: smoother.run.mag_sigma_deg
        (_part("mag"),),
    ),
    NoiseGroup(
        "gnss",
        "GNSS position fixes: the receiver's white error",
        "project",
        "gnss_ins.smoother.rows:evaluate",
        (_part("gnss_white"),),
        ("gnss.sigma_h_m", "gnss.sigma_h_m", "gnss.sigma_v_m"),  # east, north, up
    ),
    NoiseGroup(
        "gnss_gm",
        "the GNSS error's Gauss-Markov chain (its σ; its τ apart)",
        "gtsam",
        "gnss_ins.smoother.solve:gauss_markov_rows",
        (_part("gnss_gm_sigma"),),
        ("gnss.correlated_sigma_h_m", "gnss.correlated_sigma_h_m", "gnss.correlated_sigma_v_m"),
    ),
)
BY_GROUP = {g.name: g for g in NOISE_GROUPS}
GROUP_KEYS = {g.name: g.keys for g in NOISE_GROUPS}
# The Gauss-Markov chain's time constant: tuned and estimated, but not a σ that scales.
CORRELATION_TIME = _part("gnss_gm_tau")
# Rows that carry no noise group's σ: the priors, and the rest (zero-velocity) factors.
OTHER_ROWS = ("prior", "zupt")


def row_sigma(cfg: SmootherConfig, group: str) -> FloatArray:
    """The σ of each row of one of the group's factors (its ``row_keys``) in ``cfg``."""
    return np.array([config_value(cfg, k) for k in BY_GROUP[group].row_keys])


def markdown_table() -> str:
    """The README's table of the groups (a test keeps the README's copy equal to this)."""
    lines = [
        "| group | rows | σ (TOML keys) | `tune` parameters |",
        "|---|---|---|---|",
    ]
    for g in NOISE_GROUPS:
        keys = ", ".join(f"`{k}`" for k in g.keys)
        parts = ", ".join(f"`{p.name}`" for p in g.parts)
        lines.append(f"| `{g.name}` | {g.rows} | {keys} | {parts} |")
    tau = CORRELATION_TIME
    lines.append(
        f"| (`gnss_gm`) | the chain's time constant τ: estimated with `[noise] "
        f"estimate_gauss_markov`, not scaled | `{tau.keys[0]}` | `{tau.name}` |"
    )
    return "\n".join(lines)
