"""Built-in example configs (the default run is paper_parabola.toml)."""
