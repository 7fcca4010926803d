# The documentation site: `mkdocs build --strict` (the [docs] extra) builds docs/ into site/ (ignored);
# `mkdocs serve` previews it. The home page is the README (docs/hooks/repo_links.py).
site_name: HydroServo
site_description: >-
  HydroServo-v0, a Gymnasium environment of a valve-controlled hydraulic cylinder with output constraints,
  the paper's model-based controllers and SAC residual agents
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/repo_links.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
# strict mode turns these warnings into failures: a broken link or anchor fails the build
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - The environment:
      - HydroServo-v0: environment.md
      - Design: design.md
      - Operating envelope: envelope.md
      - Guarantees and limits: guarantees.md
  - Controllers:
      - Reproducing the paper: reproduction.md
      - C1 over its envelope, C1-AW: c1-envelope.md
      - Model predictive control: mpc.md
  - Learned agents:
      - SAC residuals on C1: learning.md
      - Training runs: training.md
      - SAC backends: backends.md
      - Generalisation: generalization.md
      - Generalisation variants: generalization-variants.md
      - Safety supervisor: supervisor.md
      - Beyond the loop: beyond-the-loop.md
  - Running:
      - Cluster: cluster.md
      - Speed: speed.md
      - Testing: testing.md
  - Background:
      - Reading the paper: paper-reading.md
      - Notes for the residual agent: residual-notes.md
