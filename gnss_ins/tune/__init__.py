"""``gnss-ins tune``: the graph's noise levels chosen by cross-validation on the drive."""
