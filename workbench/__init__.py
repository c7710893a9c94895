"""mcplan command line and viser workbench (the only place viser is imported)."""
