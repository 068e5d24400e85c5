"""``import swarmnav``: its names load on first use, each the object of the module that holds
it, and importing it loads none of them (so it changes nothing of the caller's)."""

import subprocess
import sys

import swarmnav


def test_every_exported_name_is_its_modules_object():
    import importlib

    assert swarmnav.__all__ == sorted(swarmnav._EXPORTS)
    for name, module in swarmnav._EXPORTS.items():
        assert getattr(swarmnav, name) is getattr(importlib.import_module(module), name), name
        assert getattr(swarmnav, name).__doc__, f"{name} has no docstring"


def test_importing_swarmnav_loads_nothing_heavy():
    code = ("import sys, swarmnav; print(sorted(m for m in ('numba', 'matplotlib', "
            "'swarmnav.world', 'swarmnav.sim.engine') if m in sys.modules))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       check=True)  # fmt: skip
    assert r.stdout.strip() == "[]"


def test_both_engines_are_engines_and_say_which_is_fused():
    from swarmnav.sim.loop import ControlLoop
    from swarmnav.sim.protocol import Engine, FusedEngine, is_fused

    fused = swarmnav.make("deviation-2groups").engine
    loop = swarmnav.make("epuck-aggregation").engine  # differential drives: a ControlLoop
    assert isinstance(loop, ControlLoop)
    for engine, expected in ((fused, True), (loop, False)):
        assert isinstance(engine, Engine)
        assert isinstance(engine, FusedEngine) == expected == is_fused(engine)
        engine.step()
        assert engine.step_count == 1
