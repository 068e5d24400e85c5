"""numba's on-disk cache of swarmnav's kernels is keyed by all the package's kernel sources
(``swarmnav._jit.KernelSourcesLocator``): a kernel whose callee changed in another file is
compiled again, never loaded as it was."""

import importlib
import shutil

import pytest
from numba.core.caching import NullCache
from numba.core.registry import CPUDispatcher

from swarmnav import _jit
from swarmnav._jit import PACKAGE, KernelSourcesLocator, kernel_sources_key


def test_the_key_follows_every_kernel_source(tmp_path):
    root = tmp_path / "swarmnav"
    shutil.copytree(PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__"))
    key = kernel_sources_key(root)
    assert key == kernel_sources_key(PACKAGE)
    # A callee and its callers in different files (observe_step, called by sim.kernels and
    # sim.batch), the kernels' options, a file of kernels that imports no other.
    for rel in ["sim/observers.py", "_jit.py", "geometry/ellipse_kernels.py", "sim/batch.py"]:
        f = root / rel
        old = f.read_bytes()
        f.write_bytes(old + b"\n# changed\n")
        assert kernel_sources_key(root) != key, rel
        f.write_bytes(old)
        assert kernel_sources_key(root) == key
    # A file moved is another source.
    (root / "sim" / "observers.py").rename(root / "sim" / "observed.py")
    assert kernel_sources_key(root) != key
    (root / "sim" / "observed.py").rename(root / "sim" / "observers.py")
    # A new file of kernels counts; a file without kernels does not (no recompilation).
    (root / "sim" / "extra.py").write_text(
        "import numba\n\n\n@numba.njit\ndef f(x):\n    return x\n"
    )
    with_extra = kernel_sources_key(root)
    assert with_extra != key
    app = root / "cli" / "app.py"
    app.write_bytes(app.read_bytes() + b"\n# a comment\n")
    assert kernel_sources_key(root) == with_extra


def _kernel_modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        if _jit._KERNEL_SOURCE.search(path.read_bytes()) and path.name != "_jit.py":
            rel = path.relative_to(PACKAGE.parent).with_suffix("")
            yield importlib.import_module(".".join(rel.parts))


def test_every_cached_kernel_uses_the_key():
    key = kernel_sources_key()
    seen = 0
    for module in _kernel_modules():
        for obj in vars(module).values():
            if not isinstance(obj, CPUDispatcher) or obj.py_func.__module__ != module.__name__:
                continue
            cache = obj._cache
            if isinstance(cache, NullCache):  # (not cached: nothing to key)
                continue
            locator = cache._impl.locator
            assert isinstance(locator, KernelSourcesLocator), (module.__name__, obj)
            assert locator.key == key and locator.get_source_stamp() == key
            assert locator.get_cache_path().endswith(f"swarmnav-kernels-{key}")
            seen += 1
    assert seen > 50  # every kernel module was looked at


def test_functions_of_other_packages_keep_numbas_locators(tmp_path):
    src = tmp_path / "elsewhere.py"
    src.write_text("def f(x):\n    return x\n")
    spec = importlib.util.spec_from_file_location("elsewhere", src)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert KernelSourcesLocator.from_function(mod.f, str(src)) is None


def _saver(cache_dir: str, writer: int, saves: int, locked: bool, start) -> None:
    from numba.core.caching import IndexDataCacheFile

    cache = IndexDataCacheFile(cache_dir, "kernel-1.py311", "stamp")
    save = _jit.locked_save if locked else _jit._unlocked_save
    start.wait(300)  # (every writer imported: they all save at once)
    for i in range(saves):
        save(cache, ("signature", writer, i), ("machine code", writer, i))


def _concurrent_saves(cache_dir, locked: bool, writers: int = 4, saves: int = 100) -> int:
    """Entries that load as another's after ``writers`` processes saved at once."""
    import multiprocessing as mp

    from numba.core.caching import IndexDataCacheFile

    ctx = mp.get_context("spawn")
    # A barrier of the writers, not an event set here: each takes seconds to import, and with
    # an event one of them could make all its saves before another had begun.
    start = ctx.Barrier(writers)
    procs = [ctx.Process(target=_saver, args=(str(cache_dir), w, saves, locked, start))
             for w in range(writers)]  # fmt: skip
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    cache = IndexDataCacheFile(str(cache_dir), "kernel-1.py311", "stamp")
    return sum(cache.load(("signature", w, i)) != ("machine code", w, i)
               for w in range(writers) for i in range(saves))  # fmt: skip


def test_processes_saving_one_kernel_at_once_keep_every_signature(tmp_path):
    # numba's own save, four processes at once: entries are lost, or name another's data
    # (the crash); the locked save in a keyed directory keeps all 400 entries and their data.
    keyed = tmp_path / "swarmnav-kernels-0123"
    keyed.mkdir()
    assert _concurrent_saves(keyed, locked=True) == 0
    assert (keyed / _jit.LOCK_NAME).exists()
    # Reference: without the lock, the same saves lose some (the race this lock closes).
    plain = tmp_path / "swarmnav-kernels-4567"
    plain.mkdir()
    assert _concurrent_saves(plain, locked=False) > 0


_LITERAL_PROBE = """
import importlib, json, sys
from numba.core.registry import CPUDispatcher
from swarmnav._jit import PACKAGE
from swarmnav.scenario import load_scenario, resize_scenario
from swarmnav.world import World, run_worlds

dev, _ = load_scenario("deviation-2groups")
World(dev.with_overrides(max_steps=300)).run()
run_worlds([World(resize_scenario(dev, n).with_overrides(max_steps=200)) for n in (6, 13)])
rooms, _ = load_scenario("rooms")
World(rooms.with_overrides(max_steps=200)).run()
found = []
for path in sorted(PACKAGE.rglob("*.py")):
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    if rel.name == "__main__":
        continue
    module = importlib.import_module(".".join(rel.parts))
    for name, obj in vars(module).items():
        if isinstance(obj, CPUDispatcher):
            found += [f"{module.__name__}.{name}{sig}" for sig in obj.signatures
                      if "Literal[int]" in str(sig)]
print(json.dumps(sorted(set(found))))
"""


def test_no_kernel_is_compiled_for_a_literal_integer():
    # A kernel called from another with an integer constant is typed Literal[int] when no
    # int64 compilation of it exists in the process yet, else cast to that: which of the two
    # depends on the process's history, and caching both crashed a later process (a batch
    # after a full test run). Kernels pass integer constants as np.int64(...). The probe runs
    # in a process of its own: in this one, earlier tests may have compiled the int64 forms.
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _LITERAL_PROBE], capture_output=True, text=True,
                       timeout=600, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1]) == []


def _compile_one(locked: bool, start, results) -> None:
    import numpy as np
    from numba.core.dispatcher import Dispatcher

    if not locked:
        # The reference: numba alone, and no process saves its kernel before every one has
        # compiled it, so that none can load another's, however the processes are scheduled.
        from numba.core import caching

        Dispatcher.compile = _jit._unlocked_compile
        save = caching.IndexDataCacheFile.save

        def save_after_all(self, key, data):
            start.wait(300)
            save(self, key, data)

        caching.IndexDataCacheFile.save = save_after_all
    from swarmnav.sim.batch import pairwise_sum

    start.wait(300)  # (every process imported, so all of them call the kernel at once)
    pairwise_sum(np.ones(16), 0, 16)
    results.put(sum(pairwise_sum.stats.cache_misses.values()))


def _compiles_at_once(cache_dir, locked: bool, processes: int = 2) -> int:
    """How many of ``processes`` processes, starting at once on an empty cache, compiled the
    kernel rather than loading it."""
    import multiprocessing as mp
    import os

    ctx = mp.get_context("spawn")
    # A barrier of the children, not an event set by this process: they take seconds to
    # import, each its own, and with an event one of them could find the other's kernel saved.
    start, results = ctx.Barrier(processes), ctx.Queue()
    old = os.environ.get("NUMBA_CACHE_DIR")
    os.environ["NUMBA_CACHE_DIR"] = str(cache_dir)  # (the children's, from their start)
    try:
        procs = [ctx.Process(target=_compile_one, args=(locked, start, results))
                 for _ in range(processes)]  # fmt: skip
        for p in procs:
            p.start()
    finally:
        if old is None:
            del os.environ["NUMBA_CACHE_DIR"]
        else:
            os.environ["NUMBA_CACHE_DIR"] = old
    misses = sum(results.get(timeout=300) for _ in procs)
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    return misses


def test_processes_needing_one_kernel_at_once_compile_it_once(tmp_path):
    # With the compile lock the second process waits for the first and loads its kernel;
    # numba alone compiles it in both (the reference, so the test can see the difference).
    assert _compiles_at_once(tmp_path / "locked", locked=True) == 1
    assert _compiles_at_once(tmp_path / "plain", locked=False) == 2


def _compiled_call_graph() -> tuple[dict, dict]:
    """Every swarmnav kernel by name, and for each the kernels its source calls by name."""
    import pkgutil
    import types

    import swarmnav

    def codes(co):
        yield co
        for c in co.co_consts:
            if isinstance(c, types.CodeType):
                yield from codes(c)

    kernels: dict[str, CPUDispatcher] = {}
    for info in pkgutil.walk_packages(swarmnav.__path__, "swarmnav."):
        if info.name.endswith("__main__") or ".ros2" in info.name or ".envs" in info.name:
            continue  # the CLI's entry point; optional extras with no kernels of their own
        mod = importlib.import_module(info.name)
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__.startswith("swarmnav."):
                kernels[f"{obj.py_func.__module__}.{obj.py_func.__qualname__}"] = obj
    calls: dict[str, set[str]] = {}
    for key, d in kernels.items():
        glob = d.py_func.__globals__
        calls[key] = {
            f"{v.py_func.__module__}.{v.py_func.__qualname__}"
            for co in codes(d.py_func.__code__)
            for n in co.co_names
            if isinstance(v := glob.get(n), CPUDispatcher)
        }
    return kernels, calls


def test_no_compiled_caller_reaches_a_parallel_kernel_through_another():
    # A cached kernel whose callee calls a parallel kernel, compiled in a process that loaded
    # that callee from the cache, crashed once loaded itself (run_steps over the contact pass,
    # after a `swarmnav bench --robots`). A kernel that calls a parallel one is Python's alone.
    kernels, calls = _compiled_call_graph()
    assert "swarmnav.sim.kernels.run_steps" in kernels and len(kernels) > 100
    parallel = {k for k, d in kernels.items() if d.targetoptions.get("parallel")}
    assert "swarmnav.sim.physics._sweep_parallel" in parallel
    callers_of_parallel = {k for k, c in calls.items() if c & parallel and k not in parallel}
    assert "swarmnav.sim.physics.resolve_listed" in callers_of_parallel  # the graph sees calls
    called_from_compiled = {k for c in calls.values() for k in c}
    assert callers_of_parallel & called_from_compiled == set()


@pytest.mark.acceptance
def test_a_scenario_after_a_throughput_bench_loads_from_the_cache(tmp_path):
    # The sequence that crashed before the contact pass had a serial twin: a throughput bench
    # caches the contact pass, a scenario then compiles run_steps over it from the cache, and
    # the next scenario run loads that run_steps (exit 139). Three fresh processes, one cache.
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    scenario = [sys.executable, "-m", "swarmnav.experiments.bench", "--scenario",
                "deviation-2groups", "coordinated"]  # fmt: skip
    robots = [sys.executable, "-m", "swarmnav.cli", "bench", "--robots", "10000", "--steps", "40"]
    for cmd in (robots, scenario, scenario):
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900,
                           check=False)  # fmt: skip
        assert r.returncode == 0, (cmd, r.returncode, r.stderr[-1500:])
