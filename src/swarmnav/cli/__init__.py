"""The ``swarmnav`` command line: a typer application whose commands live in this package's
modules, each registered by its own ``@app.command()``."""

from swarmnav.cli import bench, paper, plan, ros2, run, sweep, view  # noqa: F401  (commands)
from swarmnav.cli.app import app, main

__all__ = ["app", "main"]
