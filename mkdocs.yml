# The documentation site: .venv/bin/mkdocs serve -a 127.0.0.1:8000, or mkdocs build --strict
# (make lint runs it). docs/configuration.md is filled at build time from the config
# dataclasses by docs/hooks/config_reference.py. No plugin here needs the network.
site_name: designrl
site_description: Terrain-conditioned selection of modular robot designs with a DQN
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  # No web fonts: the site reads the same offline.
  font: false

# The hook module and the screenshot script live under docs/ but are not pages.
exclude_docs: |
  hooks/
  screenshot_mlflow.py
  __pycache__/

hooks:
  - docs/hooks/config_reference.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  # Pages quote tested files verbatim (the plug-in example is tests/plugins/still_controller.py).
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

nav:
  - Home: index.md
  - The model: model.md
  - Training: training.md
  - Selection and evaluation: selection-and-evaluation.md
  - Sweeps and clusters: sweeps-and-clusters.md
  - The explorer: explorer.md
  - Controllers: controllers.md
  - Benchmarks and results: benchmarks-and-results.md
  - Reliability and security: security-and-deployment.md
  - Configuration: configuration.md
  - Development: development.md
  - Status: status.md
