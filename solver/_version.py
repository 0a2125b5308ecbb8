"""The package version (read by pyproject.toml's dynamic version and by `ascent-network --version`)."""
__version__ = "0.2.0"
