"""Evaluation: estimated trajectories against truth or withheld fixes."""
