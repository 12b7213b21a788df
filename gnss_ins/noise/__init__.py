"""The noise model from data: Allan deviation of the IMU (``gnss-ins allan``) and the
free-inertial time it implies."""
