"""The smoother's measurement model: what is measured and how each factor predicts it.

``problem`` turns a recording into a smoothing problem (states, fixes, preintegrated IMU,
priors, initial values); ``residuals`` holds every factor's residual and Jacobians as numpy
(tested against numerical derivatives) and the calibration vector's layout; ``dense`` the
IMU sub-samples between states. The graph itself is assembled and solved in
:mod:`gnss_ins.smoother`.
"""
