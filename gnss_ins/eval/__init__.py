"""Evaluation metrics: estimated trajectories against truth (``metrics``) or against the fixes
an outage withheld (``withheld``, the project's one withheld-fix metric). Pure functions of
plain trajectories, on the floor below the estimators that score themselves with them; the
``eval`` command is :mod:`gnss_ins.runs.eval`, the consistency check against simulated
truth :mod:`gnss_ins.smoother.consistency`."""
