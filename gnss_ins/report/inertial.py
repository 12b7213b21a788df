"""The reports' free-inertial section: predicted time within 2 m / 10 m beside the outages'.

The prediction is :func:`gnss_ins.allan.inertial.prediction` of the IMU noise model (the
Allan terms of ``gnss-ins allan`` where given, else the config's ``[imu]`` values, through
:func:`gnss_ins.allan.model.noise_terms`). The measured time of an outage run is the time
from the outage's start until its error at the withheld fixes first exceeds the limit
("> D s" when it never does within the outage's D seconds).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from numpy.typing import NDArray

from gnss_ins.allan.deviation import AxisFit
from gnss_ins.allan.inertial import prediction
from gnss_ins.allan.model import noise_terms
from gnss_ins.config.smoother import ImuNoise
from gnss_ins.report.html import Section, Table

LIMITS_M = (2.0, 10.0)


def measured_time_within_s(
    t_since_start_s: NDArray[np.float64], error_m: NDArray[np.float64], limit_m: float
) -> float | None:
    """Seconds from the outage's start to the first withheld fix whose error exceeds
    ``limit_m``; None when none does."""
    order = np.argsort(t_since_start_s)
    t, e = t_since_start_s[order], error_m[order]
    over = np.flatnonzero(np.isfinite(e) & (e > limit_m))
    return float(t[over[0]]) if over.size else None


def outage_rows(
    estimator: str,
    start_s: float,
    duration_s: float,
    t_since_start_s: NDArray[np.float64],
    error_m: NDArray[np.float64],
) -> list[tuple[str, str]]:
    """The measured rows of one outage run: time within each limit (or "> D s")."""
    rows = []
    for lim in LIMITS_M:
        got = measured_time_within_s(t_since_start_s, error_m, lim)
        text = f"> {duration_s:g} s (never exceeded)" if got is None else f"{got:.0f} s"
        rows.append(
            (f"outage at {start_s:g} s ({duration_s:g} s), {estimator} within {lim:g} m", text)
        )
    return rows


def free_inertial_section(
    imu: ImuNoise,
    measured: Sequence[tuple[str, str]] = (),
    gyro: Sequence[AxisFit] | None = None,
    accel: Sequence[AxisFit] | None = None,
    source: str | None = None,
) -> Section:
    """The section: the prediction, then the ``measured`` rows (e.g. :func:`outage_rows`);
    ``gyro``/``accel`` the allan fits when the user gave them."""
    pred = prediction(noise_terms(gyro, accel, imu), LIMITS_M)
    times = cast(dict[str, float], pred["time_within_s"])
    if source is None:
        source = (
            "the Allan terms of gnss-ins allan" if gyro or accel else "the config's [imu] values"
        )
    rows = [(f"predicted, within {k} m", f"{v:.0f} s") for k, v in times.items()]
    note = (
        f"Free-inertial time predicted from {source} ({pred['model']}); "
        + ("residual bias included." if pred["bias_included"] else "no residual bias known.")
        + " The estimators keep their other aids during an outage (the smoother its "
        "non-holonomic, magnetometer and rest factors), so they may outlast the prediction."
    )
    return Section(
        "Free-inertial time",
        paragraphs=(note,),
        tables=(Table("Predicted and measured", [*rows, *measured]),),
    )
