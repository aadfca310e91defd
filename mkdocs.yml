site_name: maglev_env
site_description: Gymnasium environments and eigenvalue diagnostics for the dynamic instability of EDS maglev vehicles
docs_dir: docs
site_dir: site
exclude_docs: |
  scripts/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments:
      - Overview: environments.md
      - Maglev3DOF-v0: envs/Maglev3DOF-v0.md
      - Maglev3DOFDivergence-v0: envs/Maglev3DOFDivergence-v0.md
      - Maglev3DOFRamp-v0: envs/Maglev3DOFRamp-v0.md
      - Maglev5DOF-v0: envs/Maglev5DOF-v0.md
      - Maglev5DOFRamp-v0: envs/Maglev5DOFRamp-v0.md
      - Maglev5DOFSlipYaw-v0: envs/Maglev5DOFSlipYaw-v0.md
  - Command line: command-line.md
  - Physics: physics.md
  - Controllers and comparisons: controllers.md
  - Baselines and thresholds: baselines.md
  - Scale-out on Ray: scale.md
  - Benchmarks: benchmarks.md
  - Examples: examples.md
  - Layout and tests: layout.md
  - API reference: api.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            extensions:
              - docs/scripts/sphinx_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
