site_name: swarmnav
site_description: Hierarchical navigation of robotic swarms, after Santos & Chaimowicz.
docs_dir: docs
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
# Every link and anchor must resolve (a warning, which --strict makes an error).
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
hooks:
  - docs/hooks/scenario_reference.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            docstring_style: null
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
nav:
  - Home: index.md
  - Tutorials:
      - The world loop: tutorials/world-loop.md
      - The controller on your own robots: tutorials/your-robots.md
      - Planning on a map: tutorials/planning.md
      - A sweep: tutorials/sweep.md
      - ROS 2: tutorials/ros2.md
  - Using it:
      - Command line: cli.md
      - The replay in the browser: viewer.md
      - Scenario file: scenario.md
      - Python API: api.md
      - Learning environments: envs.md
      - Robot models, noise and sensing: robots.md
      - ROS 2 bridge: ros2.md
  - The method:
      - The method, equation by equation: method.md
      - Where each equation lives: equations.md
      - Choices the paper leaves open: choices.md
      - Holding together without a contact pass: cohesion.md
      - Many groups among obstacles: multigroup.md
  - Results:
      - The scalability experiment (Fig. 8): scalability.md
      - Benchmarks: benchmarks.md
  - Design notes: design.md
  - API reference: reference.md
