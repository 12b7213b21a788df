"""The factor graph of a drive: states, IMU preintegration, and the project's own factors.

Only this package and :mod:`gnss_ins.smoother` import gtsam; :mod:`gnss_ins.graph.factors`
is pure numpy so its residuals and Jacobians can be tested against numerical derivatives.
"""
