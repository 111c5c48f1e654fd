"""Guidance and control of the i-Boat2 paper: start frame, path following, sway suppression, thrust allocation."""
