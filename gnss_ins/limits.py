"""What gnss-ins accepts: sensor ranges, plausible physical values and supported rates.

One place for the numbers the readers check data against and the estimators rely on. The
reader (:mod:`gnss_ins.io.assemble`) drops samples outside the sensor ranges (counted),
refuses an IMU slower than :data:`IMU_MIN_RATE_HZ` when an estimator needs it, and warns
(``ReadReport.warnings``) outside the recommended rates and the plausible Earth field.

Sensor ranges (VN-100 datasheet; any car IMU the lab uses is inside them)
    accelerometer ±16 g, gyro ±2000 °/s, magnetometer ±2.5 G. A sample beyond these is not
    a measurement (a parse error, a driver bug, a damaged message).

Glitches inside the ranges
    one sample that jumps from both its (agreeing) neighbours by more than 3 g or 1 rad/s
    is not a car either (:mod:`gnss_ins.glitches`): the reader leaves it out, counted.

Supported rates
    IMU: the smoother preintegrates between 1 Hz states and carries each state to the
    non-holonomic sub-samples at 5 Hz with the IMU increments; the baseline low-passes at
    0.5 Hz and differentiates the yaw rate for x_c. Below 10 Hz a 3-s turn holds too few
    samples for either (a 1 Hz simulated IMU gives x_c 0.68 or 0.09 m for a true 0.30 m),
    so an IMU slower than :data:`IMU_MIN_RATE_HZ` is refused; 20 Hz and more is recommended
    (the lab's VN-100 runs at 40 Hz). Faster than :data:`IMU_MAX_RATE_HZ` is warned about:
    no such sensor gives it, the stamps are wrong.
    GNSS: fixes at 0.5-10 Hz are what the estimators were tested with (the pucks give
    1 Hz); outside that range reading warns.
"""

from __future__ import annotations

from gnss_ins.conventions import STANDARD_GRAVITY_MPS2

ACCEL_RANGE_MPS2 = 16.0 * STANDARD_GRAVITY_MPS2
"""Largest |component| of a specific-force sample, m/s² (±16 g)."""

GYRO_RANGE_RADPS = 2000.0 * 3.141592653589793 / 180.0
"""Largest |component| of an angular-rate sample, rad/s (±2000 °/s)."""

MAX_FIELD_T = 1e-3
"""Largest plausible magnetometer reading or hard iron, tesla (10 G: four times the VN-100's
±2.5 G range)."""

EARTH_FIELD_T = (20e-6, 70e-6)
"""Earth's field strength anywhere on the surface, tesla (20-70 µT)."""

MAG_UNIT_FIELD_T = (5e-6, 150e-6)
"""Median |B| a magnetometer unit may give, tesla: the Earth's field with room for a car's
hard iron (a calibrated lab drive reads 10-72 µT); outside it the unit is wrong."""

IMU_MIN_RATE_HZ = 10.0
"""Slowest IMU the estimators accept (see the module docstring)."""

IMU_MAX_RATE_HZ = 800.0
"""Fastest IMU output of the kind the lab uses (the VN-100's IMU data at up to 800 Hz); a
faster rate is not a sensor's but of stamps bunched or mis-scaled, and reading warns."""

IMU_RECOMMENDED_RATE_HZ = 20.0
"""Slowest IMU that reads without a warning."""

GNSS_RATE_HZ = (0.5, 10.0)
"""GNSS fix rates the estimators were tested with; outside them reading warns."""

GLITCH_ACCEL_MPS2 = 3.0 * STANDARD_GRAVITY_MPS2
"""Smallest one-sample accelerometer jump (from both neighbours, which agree) that is a
glitch rather than a car, m/s² (3 g; :mod:`gnss_ins.glitches`). A car's largest genuine
one-sample peak in the real recordings is 14.4 m/s² (a pothole on drive1)."""

GLITCH_GYRO_RADPS = 1.0
"""Smallest one-sample gyro jump that is a glitch, rad/s (57 °/s; the real recordings'
largest genuine one-sample peak is 0.25 rad/s)."""
