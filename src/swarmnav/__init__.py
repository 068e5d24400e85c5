"""swarmnav: hierarchical navigation of robotic swarms (Santos & Chaimowicz).

    import swarmnav

    world = swarmnav.make("aggregation")      # a bundled name, a YAML file or a Scenario
    while not world.done():
        world.step()
    world.metrics()

The names below are loaded on first use, so ``import swarmnav`` is light and changes nothing
of the caller's (matplotlib's backend included).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "make": "swarmnav.world",
    "World": "swarmnav.world",
    "RunResult": "swarmnav.world",
    "run_worlds": "swarmnav.world",
    "Simulator": "swarmnav.sim.engine",
    "StreamingRecorder": "swarmnav.sim.recorder",
    "safe_velocities": "swarmnav.control.safety",
    "Controller": "swarmnav.control.controller",
    "Ellipse": "swarmnav.geometry.ellipse",
    "Scenario": "swarmnav.scenario",
    "ScenarioError": "swarmnav.scenario",
    "load_scenario": "swarmnav.scenario",
    "SwarmState": "swarmnav.sim.state",
    "initial_state": "swarmnav.sim.placement",
    "RobotModel": "swarmnav.sim.robots",
    "DoubleIntegrator": "swarmnav.sim.robots",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
