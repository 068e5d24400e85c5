"""Learning on top of the abstraction: Gymnasium and PettingZoo environments (the ``rl``
extra: ``pip install 'swarmnav[rl]'``).

    import swarmnav.envs

    env = swarmnav.envs.make_parallel("deviation-2groups")      # PettingZoo: a group an agent
    env = swarmnav.envs.make_env("deviation-2groups")           # Gymnasium: one world
    envs = swarmnav.envs.make_vector("deviation-2groups", 64)   # Gymnasium: 64 worlds at once

A group's action moves its ellipse (a target or a velocity, ``swarmnav.envs.core``); its robots
follow eq. 4 and the safety layer, as in a ``World``. The names below are loaded on first use:
importing this package does not import Gymnasium or PettingZoo, and ``import swarmnav`` never
does.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "make_parallel": "swarmnav.envs.parallel",
    "SwarmParallelEnv": "swarmnav.envs.parallel",
    "make_env": "swarmnav.envs.gym",
    "make_vector": "swarmnav.envs.gym",
    "SwarmEnv": "swarmnav.envs.gym",
    "SwarmVectorEnv": "swarmnav.envs.gym",
    "NotBatchable": "swarmnav.envs.gym",
    "RewardWeights": "swarmnav.envs.core",
    "GroupTask": "swarmnav.envs.core",
    "ACTIONS": "swarmnav.envs.core",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        try:
            module = importlib.import_module(_EXPORTS[name])
        except ImportError as exc:
            if exc.name in ("gymnasium", "pettingzoo"):
                raise ImportError(
                    f"swarmnav.envs.{name} needs {exc.name}: pip install 'swarmnav[rl]'"
                ) from exc
            raise
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
