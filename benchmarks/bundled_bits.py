"""Fingerprints of the bundled scenarios' runs, to compare two checkouts bit for bit (JSON).

Every bundled scenario with each of its methods (both where it has two) runs 2,000 steps, then
a batch of three ``deviation-2groups`` worlds runs 1,500; each run prints the SHA-256 (first 16
hex digits) of its robots' positions and velocities and its ellipses and rates, and of its
metrics without the times. A refactoring that is meant to change nothing must leave every line
the same::

    python benchmarks/bundled_bits.py > before.jsonl   # (on the old checkout)
    python benchmarks/bundled_bits.py > after.jsonl
    diff before.jsonl after.jsonl
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

import swarmnav
from swarmnav.scenario import bundled_names, load_scenario
from swarmnav.world import run_worlds

STEPS = 2000


def digest(*arrays: np.ndarray) -> str:
    """SHA-256 of the arrays' bytes, in order (16 hex digits)."""
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def state_digest(world: swarmnav.World) -> str:
    st, ctl = world.state, world.controller
    return digest(st.positions, st.velocities, ctl.params, ctl.rates)


def without_times(d: Any) -> Any:
    """The metrics without the figures that measure the machine (times and rates)."""
    if isinstance(d, dict):
        return {k: without_times(v) for k, v in d.items()
                if not (k.endswith("_s") or "time" in k or k == "timings")}  # fmt: skip
    if isinstance(d, list):
        return [without_times(v) for v in d]
    return d


def methods_of(name: str) -> list[str]:
    sc, _ = load_scenario(name)
    if len(sc.groups) == 1:
        return [sc.method]
    return ["coordinated", "abstraction-only" if sc.map is not None else "uncoordinated"]


def main() -> None:
    for name in bundled_names():
        for method in methods_of(name):
            world = swarmnav.make(name, max_steps=STEPS, method=method)
            metrics = world.run().metrics
            text = json.dumps(without_times(metrics), sort_keys=True, default=str)
            print(json.dumps({"scenario": name, "method": method, "steps": metrics["steps"],
                              "state": state_digest(world),
                              "metrics": hashlib.sha256(text.encode()).hexdigest()[:16]}),
                  flush=True)  # fmt: skip
    worlds = [swarmnav.make("deviation-2groups", max_steps=1500, seed=s) for s in range(3)]
    run_worlds(worlds)
    print(json.dumps({"batch": [state_digest(w) for w in worlds]}), flush=True)


if __name__ == "__main__":
    main()
