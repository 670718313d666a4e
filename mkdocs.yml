site_name: refsync
site_description: Stochastic analysis of synchronization in supermarket refrigeration systems
repo_name: refsync
docs_dir: docs
exclude_docs: |
  griffe_refsync.py
site_dir: site
strict: true

theme:
  name: material
  font: false            # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: blue grey

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  # The examples are jupytext percent scripts (examples/*.py, linked as docs/examples):
  # executed at every build, no cache, and an error in a cell fails the build.
  - mkdocs-jupyter:
      include: ["examples/*.py"]
      # REFSYNC_DOCS_EXECUTE=false only for the test suite's build check, which executes
      # the examples in a test of their own (tests/test_docs.py).
      execute: !ENV [REFSYNC_DOCS_EXECUTE, true]
      allow_errors: false
      cache: false
      kernel_name: python3
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/griffe_refsync.py:ShortNumpyEntries
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false

# Guides and API pages of other work add one line each below.
nav:
  - Home: index.md
  - Examples:
      - Quickstart: examples/quickstart.py
      - "The paper's Fig. 4, step by step": examples/figure4.py
      - The three clocks: examples/clocks.py
      - A sweep on a local Dask cluster: examples/sweep_dask.py
      - A heterogeneous store: examples/heterogeneous_store.py
  - Guides:
      - The model: model.md
      - Switching noise: noise.md
      - Reproducing Fig. 4: reproduction.md
      - Plant files: config.md
      - Measuring synchronization: synchronization.md
      - The compressor rack and its costs: compressor.md
      - "Designing de-synchronization: refsync design": design.md
      - "Remedies in the kernels: dither and lockout": remedies.md
      - Sweeps: sweeps.md
      - Performance: performance.md
      - Errors: errors.md
  - API reference:
      - Top level: api/index.md
      - Model: api/model.md
      - Simulation and results: api/simulation.md
      - Noise: api/noise.md
      - Analysis: api/analysis.md
      - Sweeps: api/sweeps.md
      - Plots: api/plots.md
