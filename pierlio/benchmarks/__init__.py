"""Runs and reports: closed-loop Table II, decay tests, speed benchmarks."""
