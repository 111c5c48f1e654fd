"""Bytes <-> measurements for the boat's devices, and the measurement types every layer shares."""
