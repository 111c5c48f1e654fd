"""Pieces every layer may import: the exception root, strict parameter models, time helpers."""
