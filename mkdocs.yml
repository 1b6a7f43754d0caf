site_name: fitmatch
site_description: "Robust geometric model fitting for multi-view vision: K-slack outlier removal and joint fitting & matching (EFM)"
docs_dir: docs
strict: true
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/roles.py
  - docs/hooks/results_files.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false
            filters: ["!^_"]
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Robust homography: tutorials/robust-homography.md
      - Multi-model fitting: tutorials/multi-model.md
      - Joint fitting & matching: tutorials/joint-matching.md
      - Known-rotation SfM: tutorials/sfm.md
      - Batch runs: tutorials/batch.md
  - Guides:
      - "find_homography": guide/robust-homography.md
      - Multi-model fitting: guide/multi-model.md
      - Joint fitting & matching: guide/joint-matching.md
      - Engines: guide/engines.md
      - "Cones in K-slack (SOCP)": guide/socp.md
      - Input contracts: guide/input-contracts.md
      - Command line: guide/cli.md
  - API reference:
      - Overview: api/index.md
      - K-slack and its problems: api/kslack.md
      - Robust homography: api/find_homography.md
      - Multi-model fitting (PEARL): api/pearl.md
      - Models (homography, fundamental): api/models.md
      - Joint fitting & matching (EFM): api/efm.md
      - Features: api/features.md
      - Assignment engine: api/assignment.md
      - Errors: api/errors.md
      - Data sets: api/datasets.md
      - Evaluation: api/evaluation.md
      - Input, output, saved results: api/io.md
      - Figures: api/plotting.md
  - Results:
      - K-slack paper: results/kslack-paper.md
      - Fit-&-match paper: results/efm-paper.md
      - Results log: log/index.md
  - Architecture: architecture.md
