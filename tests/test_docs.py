"""The documentation site (``mkdocs.yml``, ``docs/``): it builds with ``--strict`` (every link
and anchor resolves), its scenario reference is the schema's, and the README stays a front
door."""

import inspect
import subprocess
import sys
from pathlib import Path

from swarmnav.scenario import Scenario
from swarmnav.schema_doc import _walk, field_comments, scenario_reference

ROOT = Path(__file__).resolve().parents[1]


def test_the_site_builds_strict_and_shows_every_scenario_field(tmp_path):
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300,
                       check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    page = (site / "scenario" / "index.html").read_text(encoding="utf-8")
    for _, model in _walk(Scenario):
        assert f'id="{model.__name__.lower()}"' in page, model.__name__
        for name in model.model_fields:
            assert f"<code>{name}</code>" in page, (model.__name__, name)
    reference = (site / "reference" / "index.html").read_text(encoding="utf-8")
    assert "swarmnav.world.make" in reference and "swarmnav.control.safety" in reference


def test_every_scenario_field_is_described():
    # In a comment on (or above) the field, or by name in its section's docstring.
    missing = []
    for _, model in _walk(Scenario):
        comments = field_comments(model)
        doc = inspect.getdoc(model) or ""
        missing += [f"{model.__name__}.{f}" for f in model.model_fields
                    if f not in comments and f"``{f}``" not in doc]  # fmt: skip
    assert missing == []


def test_the_reference_follows_the_schema():
    text = scenario_reference()
    # A bound and a default from the schema, a comment from the source.
    assert "| `rate` | number (> 0, <= 1) | `0.2` |" in text
    assert "| `count` | integer (>= 1, <= 10000000) | required |" in text
    assert "repulsion range (centre to centre)" in text


def test_the_readme_is_a_front_door():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.encode()) < 15_000
    assert "make demo" in readme and "make test" in readme


def _scenario_blocks() -> list[tuple[str, str]]:
    import re

    out = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for block in re.findall(r"```yaml\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
            if block.startswith("name:") and "\ngroups:" in block:
                out.append((page.relative_to(ROOT).as_posix(), block))
    return out


def test_every_scenario_in_the_docs_loads_and_places_its_robots(tmp_path):
    import swarmnav

    blocks = _scenario_blocks()
    assert {page for page, _ in blocks} >= {"README.md", "docs/scenario.md"}
    for k, (page, text) in enumerate(blocks):
        f = tmp_path / f"{k}.yaml"
        f.write_text(text)
        scenario, _ = swarmnav.load_scenario(f)
        state, outside = swarmnav.initial_state(scenario)  # raises if it cannot place them
        assert len(state.positions) == sum(g.robots.count for g in scenario.groups), page
        assert outside == 0, page


#: The modules of the API reference (docs/reference.md).
REFERENCE = ["swarmnav.world", "swarmnav.scenario", "swarmnav.control.controller",
             "swarmnav.control.safety", "swarmnav.geometry.ellipse", "swarmnav.sim.robots",
             "swarmnav.sim.state", "swarmnav.sim.protocol", "swarmnav.planning.facade",
             "swarmnav.control.obstacles", "swarmnav.geometry.walls",
             "swarmnav.planning.schedule", "swarmnav.envs.core", "swarmnav.envs.parallel",
             "swarmnav.envs.gym", "swarmnav.sim.stepped"]  # fmt: skip


def test_every_public_name_of_the_reference_has_a_docstring():
    import importlib
    import inspect

    missing = []
    for name in REFERENCE:
        module = importlib.import_module(name)
        assert module.__doc__, name
        assert f"::: {name}" in (ROOT / "docs" / "reference.md").read_text(encoding="utf-8")
        for attr, obj in vars(module).items():
            if attr.startswith("_") or getattr(obj, "__module__", None) != name:
                continue
            target = getattr(obj, "py_func", obj)  # a compiled kernel: its Python function
            if not (inspect.isclass(target) or inspect.isfunction(target)):
                continue
            if not inspect.getdoc(target):
                missing.append(f"{name}.{attr}")
            if inspect.isclass(target):
                for member, value in vars(target).items():
                    if member.startswith("_"):
                        continue
                    if (inspect.isfunction(value) or isinstance(value, property)) and not (
                        value.__doc__
                    ):
                        missing.append(f"{name}.{attr}.{member}")
    assert missing == []
