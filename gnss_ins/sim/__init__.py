"""The drive simulator: scenarios, vehicle kinematics and sensor error models with known truth."""
