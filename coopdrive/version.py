"""The package version, in a module of its own so that any layer (the log manifest, the
CLI) can name it without importing the package root and what the root registers."""

__version__ = "0.1.0"  # keep equal to pyproject.toml's [project] version
