"""Atomic file writes: a temporary file in the same folder, then a rename.

A reader never sees a half-written results file, and a run killed mid-write leaves the previous
file (or none) in place.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp"
    )
    os.close(fd)
    # mkstemp creates the file private (0600); results are ordinary files: honour the umask.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_write_json(path: str | Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def atomic_save(path: str | Path, save: Callable[[Path], None]) -> None:
    """Run ``save(tmp_path)`` (e.g. ``fig.savefig``), then move the file into place."""
    with atomic_path(path) as tmp:
        save(tmp)


# -- reading input files -------------------------------------------------------------------------

#: The largest text file (a scenario, a map's YAML) swarmnav reads.
MAX_TEXT_BYTES = 16 * 2**20


class InputError(ValueError):
    """A file that cannot be used: ``where`` in it (``(file)``, ``line 3``), and why."""

    def __init__(self, where: str, problem: str) -> None:
        self.where, self.problem = where, problem
        super().__init__(f"{where}: {problem}")


def read_text(path: str | Path, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes (a FIFO, a device or a
    socket is refused before anything is read, so reading never blocks or runs forever)."""
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError("(file)", "no such file") from None
    except OSError as exc:
        raise InputError("(file)", f"cannot be read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError("(file)", "is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError("(file)", "is not a regular file (a FIFO, a device or a socket)")
    if st.st_size > limit:
        raise InputError("(file)", f"is {st.st_size} bytes, more than the {limit} allowed")
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise InputError("(file)", f"cannot be read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise InputError("(file)", f"is more than the {limit} bytes allowed")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError("(file)", f"is not UTF-8 text (byte {exc.start})") from None


def _unique_key_loader() -> type:
    import yaml

    class UniqueKeyLoader(yaml.SafeLoader):
        """PyYAML's safe loader, but a key given twice in a mapping is an error (the safe
        loader keeps the last one silently)."""

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:  # an unhashable key: the constructor says so below
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark
                    )
            return super().construct_mapping(node, deep)

    return UniqueKeyLoader


def load_yaml(text: str) -> Any:
    """Parse YAML safely: duplicate keys and nesting deeper than Python can follow are
    ``InputError`` (``line N`` where known), as is any syntax error."""
    import yaml

    try:
        return yaml.load(text, Loader=_unique_key_loader())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(yaml)"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        if not problem.startswith("duplicate key"):
            problem = f"YAML syntax error: {problem}"
        raise InputError(where, problem) from None
    except RecursionError:
        raise InputError("(root)", "nested too deeply") from None
