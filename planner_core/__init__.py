"""mcplan's headless planning library (never imports viser)."""
