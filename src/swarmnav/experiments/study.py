"""Parameter studies: a sweep over a grid of values of any scenario fields (``--set``).

``--set PATH=VALUES`` names a field by its dotted path into the scenario schema and the values
it takes. A path that starts with a section of the scenario (``simulation.dt``,
``completion.goal_scale``) names that field; a path into a group (``gains.k1``,
``controller.max_speed``, ``robots.radius``) names the field of every group, and
``groups[K].gains.k1`` the field of group ``K`` alone. VALUES is a comma list (``1,2,4``; each
value read as YAML: numbers, ``true``, strings) or an inclusive range ``START:STOP:STEP``
(``0.2:0.6:0.1`` is 0.2, 0.3, 0.4, 0.5, 0.6). Several ``--set`` span the grid of every
combination. Each combination (a *cell*) is validated like the scenario file before anything
runs, applied to the base scenario before it is resized to each number of robots, and stored
under its own scenario hash (with its overrides, see ``store.ResultStore.add_cell``).
"""

from __future__ import annotations

import itertools
import math
import re
import types
import typing
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from swarmnav.scenario import Group, Scenario, field_path, problem_text

#: Fields a sweep sets itself, and the option that does.
SET_BY_THE_SWEEP = {"method": "--methods", "simulation.seed": "--seeds",
                    "robots.count": "--robots"}  # fmt: skip
#: The most cells a study may have (a grid beyond is a typo, not a study).
MAX_CELLS = 10_000

_NUMBER = r"\s*[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?\s*"


class StudyError(ValueError):
    """A ``--set`` that cannot be used: ``str()`` says which and why, on one line."""


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model a field's annotation holds (through Optional, Annotated), or None."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType, typing.Annotated):
        for arg in typing.get_args(annotation):
            found = _model_of(arg)
            if found is not None:
                return found
    return None


def _check_leaf(model: type[BaseModel], parts: list[str], path: str) -> None:
    """``parts`` must name a field (not a section) of ``model``, step by step."""
    for k, name in enumerate(parts):
        fields = model.model_fields
        if name not in fields:
            known = ", ".join(fields)
            where = ".".join(parts[:k]) or "the scenario"
            raise StudyError(f"{path}: no field {name!r} in {where} (fields: {known})")
        inner = _model_of(fields[name].annotation)
        last = k == len(parts) - 1
        if inner is None and not last:
            raise StudyError(f"{path}: {'.'.join(parts[: k + 1])} is a value, not a section")
        if inner is not None and last:
            raise StudyError(f"{path}: {path} is a section; name one of its fields")
        if inner is not None:
            model = inner


def check_path(path: str, n_groups: int) -> tuple[int | str | None, list[str]]:
    """Where ``path`` points: ``(None, parts)`` for a field of the scenario, ``("all",
    parts)`` for a field of every group, ``(K, parts)`` for group ``K``'s. ``StudyError``
    if it names no field of the schema, a section, or a field the sweep sets itself."""
    if path in SET_BY_THE_SWEEP or path.removeprefix("groups.") in SET_BY_THE_SWEEP:
        raise StudyError(f"{path}: set by the sweep itself: use {SET_BY_THE_SWEEP[path]}")
    m = re.fullmatch(r"groups\[(\d+)\]\.(.+)", path)
    if m:
        k = int(m.group(1))
        if k >= n_groups:
            raise StudyError(f"{path}: the scenario has {n_groups} group(s)")
        parts = m.group(2).split(".")
        if ".".join(parts) in SET_BY_THE_SWEEP:
            raise StudyError(f"{path}: set by the sweep itself: use --robots")
        _check_leaf(Group, parts, path)
        return k, parts
    parts = path.split(".")
    if not all(parts):
        raise StudyError(f"{path!r}: expected a dotted path such as gains.k1")
    if parts[0] == "groups":
        raise StudyError(f"{path}: name a group's field as groups[K].FIELD or FIELD (every group)")
    if parts[0] in Scenario.model_fields:
        _check_leaf(Scenario, parts, path)
        return None, parts
    if parts[0] in Group.model_fields:
        _check_leaf(Group, parts, path)
        return "all", parts
    known = ", ".join(k for k in (*Scenario.model_fields, *Group.model_fields) if k != "groups")
    raise StudyError(f"{path}: no such field (a scenario's or a group's: {known})")


def parse_values(text: str) -> list[Any]:
    """``1,2,4`` (each read as YAML) or ``START:STOP:STEP`` (numbers, STOP included)."""
    s = text.strip()
    if not s:
        raise StudyError("no values: expected a comma list or START:STOP:STEP")
    if ":" in s and re.fullmatch(f"{_NUMBER}:{_NUMBER}:{_NUMBER}", s):
        start, stop, step = (float(p) for p in s.split(":"))
        if not step > 0:
            raise StudyError(f"{s}: STEP must be > 0")
        if stop < start:
            raise StudyError(f"{s}: STOP must be >= START")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_CELLS:
            raise StudyError(f"{s}: {count} values, more than {MAX_CELLS}")
        integral = all(float(p).is_integer() for p in s.split(":"))
        vals = [round(start + k * step, 12) for k in range(count)]
        return [int(v) for v in vals] if integral else vals
    if ":" in s and "," not in s:
        raise StudyError(f"{s}: expected START:STOP:STEP with three numbers")
    out = []
    for part in s.split(","):
        if not part.strip():
            raise StudyError(f"{s}: an empty value")
        try:
            v = yaml.safe_load(part)
        except yaml.YAMLError:
            raise StudyError(f"{s}: {part.strip()!r} is not a value") from None
        if isinstance(v, dict | list):
            raise StudyError(f"{s}: {part.strip()!r}: give plain values")
        out.append(v)
    if len({repr(v) for v in out}) != len(out):
        raise StudyError(f"{s}: a value is repeated")
    return out


def parse_set(spec: str, n_groups: int) -> tuple[str, list[Any]]:
    """``PATH=VALUES`` checked (``check_path``, ``parse_values``): ``(path, values)``."""
    path, eq, values = spec.partition("=")
    path = path.strip()
    if not eq or not path:
        raise StudyError(f"{spec!r}: expected PATH=VALUES, e.g. gains.k1=1,2,4")
    check_path(path, n_groups)
    try:
        return path, parse_values(values)
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None


def apply_overrides(scenario: Scenario, overrides: dict[str, Any]) -> Scenario:
    """``scenario`` with every ``path: value`` of ``overrides`` set and validated again;
    ``StudyError`` naming the path and the field when a value is not valid."""
    if not overrides:
        return scenario
    data = scenario.model_dump(mode="json")
    for path, value in overrides.items():
        where, parts = check_path(path, len(data["groups"]))
        targets = ([data] if where is None else data["groups"] if where == "all"
                   else [data["groups"][int(where)]])  # fmt: skip
        for t in targets:
            for name in parts[:-1]:
                t = t[name]
            t[parts[-1]] = value
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        shown = ", ".join(f"{k}={v}" for k, v in overrides.items())
        raise StudyError(f"{shown}: {field_path(tuple(err['loc']))}: {problem_text(err)}") from None


def grid(sets: list[tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    """Every combination of the values of ``sets`` (``parse_set``'s), in order: the cells of
    the study; ``[{}]`` for none. ``StudyError`` if a path is set twice or the grid is too
    large."""
    paths = [p for p, _ in sets]
    if len(set(paths)) != len(paths):
        dup = next(p for p in paths if paths.count(p) > 1)
        raise StudyError(f"{dup}: set twice")
    size = math.prod(len(v) for _, v in sets)
    if size > MAX_CELLS:
        raise StudyError(f"{size} combinations, more than {MAX_CELLS}")
    return [dict(zip(paths, combo, strict=True))
            for combo in itertools.product(*(v for _, v in sets))]  # fmt: skip
