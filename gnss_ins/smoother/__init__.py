"""The batch smoother: Python-driven Levenberg-Marquardt over the drive's factor graph."""
