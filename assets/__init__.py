"""The MJCF models, installed as the package data ``pitchjax.assets`` (see pyproject.toml)."""
