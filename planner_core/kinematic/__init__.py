"""Kinematic stage (paper IV-B)."""
