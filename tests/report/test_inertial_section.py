"""The reports' free-inertial section: prediction from the [imu] values, measured times."""

from __future__ import annotations

import numpy as np

from gnss_ins.allan.inertial import ImuNoiseTerms, time_within_s
from gnss_ins.config.smoother import ImuNoise
from gnss_ins.report.html import render_report
from gnss_ins.report.inertial import free_inertial_section, measured_time_within_s, outage_rows


def test_measured_time_is_the_first_fix_over_the_limit() -> None:
    t = np.array([3.0, 1.0, 2.0, 4.0])
    e = np.array([2.5, 0.5, 1.9, 12.0])
    assert measured_time_within_s(t, e, 2.0) == 3.0
    assert measured_time_within_s(t, e, 10.0) == 4.0
    assert measured_time_within_s(t, e, 20.0) is None


def test_section_shows_the_prediction_beside_the_outages() -> None:
    imu = ImuNoise()
    t = np.arange(1.0, 31.0)
    sec = free_inertial_section(imu, outage_rows("smoother", 100.0, 30.0, t, 0.1 * t))
    rows = dict(sec.tables[0].rows)
    terms = ImuNoiseTerms(
        imu.gyro_noise_density_radps_rthz,
        imu.accel_noise_density_mps2_rthz,
        imu.gyro_bias_walk_radps_rts,
        imu.accel_bias_walk_mps2_rts,
    )
    assert rows["predicted, within 2 m"] == f"{time_within_s(terms, 2.0):.0f} s"
    assert rows["outage at 100 s (30 s), smoother within 2 m"] == "21 s"
    assert rows["outage at 100 s (30 s), smoother within 10 m"] == "> 30 s (never exceeded)"
    assert "config's [imu] values" in sec.paragraphs[0]
    html = render_report("r", [sec])
    assert "Free-inertial time" in html and "within 10 m" in html
