"""Wiring only: the command line and the configuration that composes every layer's parameters."""
