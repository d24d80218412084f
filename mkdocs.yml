# The documentation site: `mkdocs build --strict` (CI, .ci/run) or `mkdocs serve`.
# Why mkdocs + mkdocs-material: docs/ stays plain Markdown that GitHub shows as it is,
# the site has offline search, and --strict fails on a broken link or anchor and on a
# page of docs/ that the nav leaves out (the `validation` table below).
site_name: MEDUSA range-only formation control
site_description: Onboard daemon, simulator and ground station for range-only ASV/AUV formations
docs_dir: docs
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
plugins:
  - search
hooks:
  - docs_hooks/site.py   # configuration.md (from the pydantic models), benchmarks.md
markdown_extensions:
  - attr_list
  - admonition
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  nav:
    not_found: warn
    omitted_files: warn
nav:
  - Home: index.md
  - User guide: user-guide.md
  - Results: results.md
  - A fleet:
      - Slots and ranging schemes: fleet.md
      - Accuracy on offset slots: fleet-accuracy.md
  - Configuration reference: configuration.md
  - Modes and faults: modes-and-faults.md
  - Security: security.md
  - Ground station:
      - Terminal monitor, QGroundControl, MAVProxy: ground-station.md
      - Web monitor: web-monitor.md
  - Hardware guide: hardware.md
  - The EvoLogics S2C modem and its emulator: modem.md
  - Architecture: architecture.md
  - Decisions: decisions.md
  - Status and known limits: status.md
  - Dependencies: dependencies.md
  - Tests: tests.md
  - Benchmarks: benchmarks.md
  - Simulation speed: speed.md
