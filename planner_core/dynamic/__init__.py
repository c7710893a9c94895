"""Dynamic stage (paper IV-C)."""
