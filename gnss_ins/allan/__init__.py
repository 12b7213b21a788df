"""The IMU's noise model from data at rest (``gnss-ins allan``).

``deviation`` the overlapping Allan deviation and the fits of its terms (white noise, bias
instability, random walk); ``model`` the rest segments read from recordings, the pooled fits
and the ``[imu]`` section / Kalibr file they give; ``inertial`` the free-inertial drift those
terms predict (how long an outage the IMU alone can bridge). The noise levels estimated
inside a solve are :mod:`gnss_ins.smoother.noise_auto`'s.
"""
