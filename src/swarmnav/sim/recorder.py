"""Recorders, off the hot path: ``Recorder`` keeps every ``stride``-th state in memory,
``StreamingRecorder`` streams them to disk in chunks, for runs too large to keep in memory.

Format: a folder holding ``meta.json``, ``group.npy`` and ``radius.npy`` (per robot, written
once), and for every chunk ``k`` the files ``steps.K.npy``, ``positions.K.npy``,
``velocities.K.npy`` and ``params.K.npy`` (``K`` = ``k`` on six digits): plain ``.npy`` files,
one per field and chunk, readable with NumPy alone and memory-mappable
(``np.load(..., mmap_mode="r")``). This needs no new dependency (neither h5py nor zarr is
installed here) and a crash loses at most the chunk in memory: each file is written to a
temporary name and renamed, and ``meta.json`` lists a chunk only once its files are complete.

Only one chunk is ever held in memory: ``chunk`` frames, by default as many as fit in
``chunk_bytes`` (64 MiB), at least one. A million-robot frame of positions and velocities in
float64 is 32 MB, so by default two frames per chunk.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarmnav.sim.engine import Simulator
from swarmnav.sim.loop import ControlLoop

Engine = Simulator | ControlLoop
FloatArray = NDArray[np.float64]

FIELDS = ("positions", "velocities")


def headings_of(sim: Engine) -> FloatArray:
    """The robots' headings now, ``(N,)`` radians: a robot model's own ``headings`` (a
    differential drive's), else the direction of each velocity (0 for a robot at rest)."""
    robots = getattr(sim, "robots", None)
    own = getattr(robots, "headings", None)
    if own is not None:
        return np.array(own, dtype=np.float64)
    v = sim.state.velocities
    moving = (v[:, 0] != 0) | (v[:, 1] != 0)
    return np.where(moving, np.arctan2(v[:, 1], v[:, 0]), 0.0)


def _save(path: Path, array: np.ndarray) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.save(f, array)
    os.replace(tmp, path)


class Recorder:
    """Keeps every ``stride``-th state: a copy, taken between steps (never inside one)."""

    def __init__(self, stride: int = 10) -> None:
        if stride < 1:
            raise ValueError("stride must be >= 1")
        self.stride = stride
        self.steps: list[int] = []
        self.positions: list[FloatArray] = []
        self.velocities: list[FloatArray] = []
        self.headings: list[FloatArray] = []
        self.params: list[FloatArray] = []

    def maybe_record(self, sim: Engine, force: bool = False) -> None:
        """Record the state now if the step is a multiple of ``stride`` (or ``force``)."""
        if force or sim.step_count % self.stride == 0:
            if self.steps and self.steps[-1] == sim.step_count:
                return
            self.steps.append(sim.step_count)
            self.positions.append(sim.state.positions.copy())
            self.velocities.append(sim.state.velocities.copy())
            self.headings.append(headings_of(sim))
            self.params.append(sim.state.params.copy())

    def arrays(self, sim: Engine) -> dict[str, np.ndarray]:
        """The recording as arrays, ready for ``numpy.savez``."""
        return {
            "steps": np.asarray(self.steps, dtype=np.int64),
            "time": np.asarray(self.steps, dtype=float) * sim.dt,
            "positions": np.asarray(self.positions),
            "velocities": np.asarray(self.velocities),
            "headings": np.array(self.headings, dtype=np.float64).reshape(
                len(self.steps), sim.state.n_robots
            ),
            "params": np.asarray(self.params),
            "group": sim.state.group.copy(),
            "radius": sim.state.radius.copy(),
        }


class StreamingRecorder:
    """Keeps every ``stride``-th state like ``Recorder``, but on disk, a chunk at a time.

    Use as a context manager (or call ``close``): the last, partial chunk is written on close.
    ``dtype`` (e.g. ``np.float32``) stores the robot arrays in a smaller type.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        stride: int = 10,
        chunk: int | None = None,
        chunk_bytes: int = 64 * 2**20,
        dtype: type | np.dtype | None = None,
    ) -> None:
        if stride < 1:
            raise ValueError("stride must be >= 1")
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.stride = stride
        self._chunk = chunk
        self._chunk_bytes = chunk_bytes
        self._dtype = dtype
        self._buffers: dict[str, np.ndarray] | None = None
        self._steps: list[int] = []
        self._n_chunks = 0
        self._last_step: int | None = None
        self._meta: dict[str, Any] = {}
        self.closed = False

    @property
    def buffered(self) -> int:
        """Frames held in memory now (never more than ``chunk``)."""
        return len(self._steps)

    @property
    def chunk(self) -> int | None:
        """Frames per chunk (known once the first frame is recorded)."""
        return self._chunk

    def _start(self, sim: Engine) -> None:
        st = sim.state
        n, g = st.n_robots, st.n_groups
        dtype = np.dtype(self._dtype or st.positions.dtype)
        if self._chunk is None:
            frame = 2 * n * 2 * dtype.itemsize + n * 8 + g * 5 * 8
            self._chunk = max(1, self._chunk_bytes // max(frame, 1))
        c = self._chunk
        self._buffers = {
            "positions": np.empty((c, n, 2), dtype=dtype),
            "velocities": np.empty((c, n, 2), dtype=dtype),
            "headings": np.empty((c, n)),
            "params": np.empty((c, g, 5)),
        }
        _save(self.path / "group.npy", np.asarray(st.group))
        _save(self.path / "radius.npy", np.asarray(st.radius))
        self._meta = {
            "format": "swarmnav-chunks-1",
            "n_robots": n,
            "n_groups": g,
            "dt": sim.dt,
            "stride": self.stride,
            "chunk": c,
            "dtype": dtype.str,
            "chunks": [],
        }
        self._write_meta()

    def _write_meta(self) -> None:
        tmp = self.path / "meta.json.tmp"
        tmp.write_text(json.dumps(self._meta))
        os.replace(tmp, self.path / "meta.json")

    def maybe_record(self, sim: Engine, force: bool = False) -> None:
        """Record the state now if the step is a multiple of ``stride`` (or ``force``)."""
        if self.closed:
            raise ValueError("recorder is closed")
        if not (force or sim.step_count % self.stride == 0):
            return
        if self._last_step == sim.step_count:
            return
        if self._buffers is None:
            self._start(sim)
        assert self._buffers is not None
        k = len(self._steps)
        st = sim.state
        self._buffers["positions"][k] = st.positions
        self._buffers["velocities"][k] = st.velocities
        self._buffers["headings"][k] = headings_of(sim)
        self._buffers["params"][k] = st.params
        self._steps.append(sim.step_count)
        self._last_step = sim.step_count
        if len(self._steps) == self._chunk:
            self.flush()

    def flush(self) -> None:
        """Write the frames in memory as a chunk (possibly partial) and empty the buffer."""
        if not self._steps or self._buffers is None:
            return
        k = len(self._steps)
        tag = f"{self._n_chunks:06d}"
        _save(self.path / f"steps.{tag}.npy", np.asarray(self._steps, dtype=np.int64))
        for name, buf in self._buffers.items():
            _save(self.path / f"{name}.{tag}.npy", buf[:k])
        self._meta["chunks"].append({"tag": tag, "frames": k, "first_step": self._steps[0]})
        self._write_meta()
        self._n_chunks += 1
        self._steps = []

    def close(self) -> None:
        if not self.closed:
            self.flush()
            self.closed = True

    def __enter__(self) -> StreamingRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def iter_chunks(path: str | os.PathLike[str], mmap: bool = True) -> Iterator[dict[str, Any]]:
    """The recording's chunks in order: ``steps``, ``positions``, ``velocities``, ``headings``
    (absent from recordings made before headings were kept), ``params`` (memory-mapped with
    ``mmap``), one chunk in memory at a time."""
    root = Path(path)
    meta = json.loads((root / "meta.json").read_text())
    mode = "r" if mmap else None
    for c in meta["chunks"]:
        tag = c["tag"]
        names = ("steps", *FIELDS, "headings", "params")
        yield {
            name: np.load(root / f"{name}.{tag}.npy", mmap_mode=mode)
            for name in names
            if (root / f"{name}.{tag}.npy").exists()
        }


def load_recording(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The whole recording in memory, in ``Recorder.arrays``' layout (for small runs)."""
    root = Path(path)
    meta = json.loads((root / "meta.json").read_text())
    chunks = list(iter_chunks(root, mmap=False))
    steps = np.concatenate([c["steps"] for c in chunks]) if chunks else np.zeros(0, np.int64)
    out: dict[str, np.ndarray] = {
        "steps": steps,
        "time": steps.astype(float) * float(meta["dt"]),
    }
    n, g = int(meta["n_robots"]), int(meta["n_groups"])
    empty = {
        "positions": (0, n, 2),
        "velocities": (0, n, 2),
        "headings": (0, n),
        "params": (0, g, 5),
    }
    for name in (*FIELDS, "headings", "params"):
        if chunks and name not in chunks[0]:
            continue  # an older recording without headings
        out[name] = np.concatenate([c[name] for c in chunks]) if chunks else np.zeros(empty[name])
    out["group"] = np.load(root / "group.npy")
    out["radius"] = np.load(root / "radius.npy")
    return out
