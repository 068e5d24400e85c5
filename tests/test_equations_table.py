"""The table of where each equation lives (docs/equations.md) stays true: every name in it
exists."""

import importlib
import re
from pathlib import Path

EQUATIONS = Path(__file__).resolve().parents[1] / "docs" / "equations.md"


def _table_names() -> list[str]:
    text = EQUATIONS.read_text(encoding="utf-8")
    table = text.split("# Where each equation lives", 1)[1].split("\n## ", 1)[0]
    return sorted(set(re.findall(r"`(swarmnav(?:\.\w+)+)`", table)))


def _resolve(dotted: str) -> object:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_name_in_the_equation_table_exists():
    names = _table_names()
    assert len(names) >= 15
    missing = []
    for name in names:
        try:
            _resolve(name)
        except (AttributeError, ModuleNotFoundError):
            missing.append(name)
    assert not missing, f"docs/equations.md names that do not exist: {missing}"
