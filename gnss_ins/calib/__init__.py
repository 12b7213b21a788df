"""Magnetometer calibration: ellipse / ellipsoid fits (:mod:`.ellipse`), the hard / soft
iron model, its checks and ``calib.json`` (:mod:`.magcal`), and ``gnss-ins calibrate``
(:mod:`.run`)."""
