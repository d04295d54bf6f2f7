# The documentation site: `make docs` (mkdocs build --strict -d site). Builds offline:
# no web fonts (theme.font: false), no plugin that needs a network.
site_name: rrmon
site_description: Contactless respiratory rate from robot cameras
docs_dir: docs
theme:
  name: material
  font: false
  features:
    - navigation.sections
plugins:
  - search
markdown_extensions:
  - tables
  # Mermaid diagrams (docs/architecture.md): Material draws them in the browser
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - toc:
      permalink: true
# the benchmark results (benchmarks/results/*.md, outside docs/) become pages of the
# site at build time, their links pointed there: tools/docs_hooks.py
hooks:
  - tools/docs_hooks.py
validation:
  links:
    not_found: warn  # a dead link fails the strict build
    anchors: warn
nav:
  - Home: index.md
  - Install: install.md
  - The method: method.md
  - Lying subjects: lying.md
  - Breathing and apnea: breathing.md
  - Heart rate: heart-rate.md
  - Why a window gives no rate: reasons.md
  - Intervals on every rate: intervals.md
  - Triage reports and the casualty board: triage.md
  - When the robot moves: motion.md
  - Several people: people.md
  - Far and dark: far-and-dark.md
  - Live monitoring: monitor.md
  - Sources and clocks: sources-and-clocks.md
  - Outputs and signals: outputs-and-signals.md
  - ROS 2 and Foxglove: ros2.md
  - Simulator: simulator.md
  - Study evaluation: evaluation.md
  - Telemetry: telemetry.md
  - Speed and memory: speed.md
  - Benchmarks: benchmarks.md
  - Held-out benchmark: heldout.md
  - Development: development.md
  - Architecture: architecture.md
