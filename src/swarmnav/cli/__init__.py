"""The ``swarmnav`` command line: a typer application whose commands live in this package's
modules, each registered by its own ``@app.command()``."""

from swarmnav.cli import bench, paper, plan, ros2, run, sweep  # noqa: F401  (they register commands)
from swarmnav.cli.app import app, main

__all__ = ["app", "main"]
