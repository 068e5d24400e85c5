"""mkdocs hook: pages generated at build time, so that they cannot drift from their sources.

- ``<!-- scenario-reference -->`` (the "Scenario file" page): the scenario's reference from its
  schema (``swarmnav.schema_doc``);
- ``<!-- readme -->`` (the home page): the README, its links made relative to the site.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

SCENARIO = "<!-- scenario-reference -->"
README = "<!-- readme -->"


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if SCENARIO in markdown:
        from swarmnav.schema_doc import scenario_reference

        markdown = markdown.replace(SCENARIO, scenario_reference())
    if README in markdown:
        root = Path(config["config_file_path"]).parent
        text = (root / "README.md").read_text(encoding="utf-8")
        text = text.replace("](docs/", "](").replace("its pages are in `docs/`", "its pages")
        markdown = markdown.replace(README, text)
    return markdown
