"""Packaged environment files (`<name>.toml`) and motion sequences (`sequences/*.seq.toml`)."""
