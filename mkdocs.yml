# Documentation site: build with `mkdocs build --strict` (needs the docs extra:
# pip install -e ".[docs]"); serve locally with `mkdocs serve`. Works offline.
site_name: psom
site_description: Parameterized Self-Organizing Maps (Walter & Ritter) for rapid learning of smooth multi-directional mappings
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false          # no web fonts: the build and the site work offline
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - 5-minute tutorial: tutorial.md
  - Example gallery: gallery.md
  - Choosing and tuning: choosing.md
  - Kernel manifolds and error bars: kernel.md
  - Error bars and calibration: error-bars.md
  - Parallelism: parallelism.md
  - Learned IK for your robot: robotics.md
  - IK for the whole workspace: robotics-workspace.md
  - C++ API: cpp.md
  - Reproduction report: reproduction.md
  - Architecture: architecture.md
  - Bad input: bad-input.md
  - API reference:
      - Core (PSOM, completion): api/core.md
      - Learning and fitting: api/learning.md
      - Kernel manifold: api/kernel.md
      - Local-PSOM and search extensions: api/local.md
      - Investment learning (Meta-PSOM): api/meta.md
      - Persistence: api/persistence.md
      - scikit-learn estimator: api/sklearn.md
      - Dask completion: api/dask.md
      - Robot kinematics: api/kinematics.md
      - Plotting: api/plot.md
      - Errors: api/errors.md

hooks:
  - docs/hooks.py

exclude_docs: |
  hooks.py

markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_source: false
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
            filters: ["!^_"]
