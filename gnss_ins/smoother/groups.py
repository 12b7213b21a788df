"""The noise groups, in one place: which σ of the configuration each kind of factor uses.

Every σ the factors read belongs to one group here, by its dotted TOML name
(``section.key``). ``--noise auto`` scales each group (:mod:`gnss_ins.smoother.noise_auto`),
``tune`` searches one log-scale per *part* (:mod:`gnss_ins.tune.space`), the solve's rows
are labelled by group (:mod:`gnss_ins.smoother.redundancy`), and the README's table of the
groups is checked against this one (``tests/smoother/test_groups.py``). Adding a σ: its
config field, its use in the factor, its key here, its default in ``configs/smoother.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Part:
    """σ that ``tune`` scales together (one log-scale parameter of the search)."""

    name: str
    keys: tuple[str, ...]


@dataclass(frozen=True)
class NoiseGroup:
    """A kind of factor and the σ its rows are whitened by."""

    name: str
    rows: str  # what the rows are
    source: str  # "gtsam": the graph's own factors; "project": the numpy rows (smoother.rows)
    parts: tuple[Part, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        """Every σ of the group, in the parts' order."""
        return tuple(k for p in self.parts for k in p.keys)


NOISE_GROUPS = (
    NoiseGroup(
        "imu",
        "preintegrated IMU between states, and the bias random walk",
        "gtsam",
        (
            Part(
                "imu_white",
                ("imu.gyro_noise_density_radps_rthz", "imu.accel_noise_density_mps2_rthz"),
            ),
            Part("imu_walk", ("imu.gyro_bias_walk_radps_rts", "imu.accel_bias_walk_mps2_rts")),
        ),
    ),
    NoiseGroup(
        "nhc",
        "non-holonomic constraint: the car's lateral and vertical velocity",
        "project",
        (Part("nhc", ("nhc.sigma_lateral_mps", "nhc.sigma_vertical_mps")),),
    ),
    NoiseGroup(
        "mag",
        "magnetometer heading (its σ, floor, and the calibration's factor)",
        "project",
        (Part("mag", ("mag.sigma_deg", "mag.sigma_deg_floor", "mag.sigma_calibration_factor")),),
    ),
    NoiseGroup(
        "gnss",
        "GNSS position fixes: the receiver's white error",
        "project",
        (Part("gnss_white", ("gnss.sigma_h_m", "gnss.sigma_v_m")),),
    ),
    NoiseGroup(
        "gnss_gm",
        "the GNSS error's Gauss-Markov chain (its σ; its τ apart)",
        "gtsam",
        (Part("gnss_gm_sigma", ("gnss.correlated_sigma_h_m", "gnss.correlated_sigma_v_m")),),
    ),
)
BY_GROUP = {g.name: g for g in NOISE_GROUPS}
GROUP_KEYS = {g.name: g.keys for g in NOISE_GROUPS}
# The Gauss-Markov chain's time constant: tuned and estimated, but not a σ that scales.
CORRELATION_TIME = Part("gnss_gm_tau", ("gnss.correlation_time_s",))
# Rows that carry no noise group's σ: the priors, and the rest (zero-velocity) factors.
OTHER_ROWS = ("prior", "zupt")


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
