"""Finding and importing rclpy from the ROS 2 wheels (the ``ros2`` extra).

The wheels put ROS's shared libraries in ``<prefix>/lib`` and in ``ros_*.libs`` folders of
``site-packages``, where the dynamic loader does not look: ``LD_LIBRARY_PATH`` must name them
when the process starts (the loader reads it once). The wheels' own bootstrapper
(``ros_wheels_bootstrapper.pth``) re-executes the interpreter with it set; that is all they
need (no ``AMENT_PREFIX_PATH``, no ``RMW_IMPLEMENTATION``: Fast DDS is the default and is
found on that path). When the bootstrapper did not run (``python -S``, an environment that
reset the variable), ``reexec_with_ros_libraries`` does the same for a command of ours: it
replaces the process by itself with the path set, keeping its pid, its arguments and every
other variable; nothing outside the process changes.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import warnings
from pathlib import Path
from types import ModuleType

MISSING_EXTRA = "swarmnav ros2: needs the ros2 extra (pip install 'swarmnav[ros2]')"
_GUARD = "SWARMNAV_ROS2_REEXEC"


class RosUnavailable(RuntimeError):
    """rclpy cannot be imported (the message is one line, ``MISSING_EXTRA`` if not installed)."""


def ros_library_dirs() -> list[str]:
    """The folders of the wheels' shared libraries, or [] if rclpy is not installed."""
    spec = importlib.util.find_spec("rclpy")
    if spec is None or spec.origin is None:
        return []
    site = Path(spec.origin).resolve().parent.parent  # .../site-packages
    prefix_lib = site.parent.parent  # <prefix>/lib (site-packages is lib/pythonX.Y/...)
    dirs = [str(prefix_lib)] if any(prefix_lib.glob("librcl.so*")) else []
    dirs += sorted(str(p) for p in site.glob("ros_*.libs") if p.is_dir())
    return dirs


def _missing_from_path(dirs: list[str]) -> list[str]:
    have = {os.path.realpath(p) for p in os.environ.get("LD_LIBRARY_PATH", "").split(":") if p}
    return [d for d in dirs if os.path.realpath(d) not in have]


def reexec_with_ros_libraries() -> None:
    """If the wheels' libraries are not on ``LD_LIBRARY_PATH``, execute this same command again
    (same pid, same arguments) with them prepended; once only. Otherwise return."""
    dirs = ros_library_dirs()
    missing = _missing_from_path(dirs)
    if not missing or os.environ.get(_GUARD):
        return
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = ":".join([*missing, *filter(None, [env.get("LD_LIBRARY_PATH")])])
    env[_GUARD] = "1"
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, list(sys.orig_argv), env)


def load_rclpy() -> ModuleType:
    """``import rclpy``, or ``RosUnavailable`` with a one-line reason."""
    if importlib.util.find_spec("rclpy") is None:
        raise RosUnavailable(MISSING_EXTRA)
    try:
        with warnings.catch_warnings():
            # The wheels' code generators import the deprecated sre_parse and sre_constants.
            warnings.simplefilter("ignore", DeprecationWarning)
            rclpy = importlib.import_module("rclpy")
            for name in ("geometry_msgs.msg", "nav_msgs.msg", "visualization_msgs.msg"):
                importlib.import_module(name)
            return rclpy
    except ImportError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        missing = _missing_from_path(ros_library_dirs())
        hint = f" (LD_LIBRARY_PATH lacks {':'.join(missing)})" if missing else ""
        raise RosUnavailable(f"swarmnav ros2: rclpy does not load: {first}{hint}") from None
