"""Simulated sensors: VLP-16, IMU, GNSS receiver, each sampling the true motion of a run."""
