"""Robot profiles (`<name>.toml`) and their cached reach polytopes (`<name>.reach.npz`)."""
