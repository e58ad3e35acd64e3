site_name: ffsat_drake
site_description: >-
  Input-output decoupling control of a free-floating satellite with a 3R arm under noise, on Drake
docs_dir: docs
# docs/ also holds the site's build code (hooks.py, config_reference.py, griffe_docstrings.py)
# and the script that makes the pictures: not pages.
exclude_docs: |
  *.py
# The studies' records (conclusion.md, vs_*.md) are pages reached from their study's page.
not_in_nav: |
  /studies/**/conclusion.md
  /studies/**/vs_*.md
  /studies/**/summary.md
  /studies/capture/grasp_momentum.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.suggest

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/griffe_docstrings.py:PackageDocstrings
            show_source: false
            show_if_no_docstring: true
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            show_bases: false
            filters: public
            heading_level: 3
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false
      include_source: true
      cache: false

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Running scenarios: guide/running.md
      - Configuring scenarios: guide/configuration.md
      - Campaigns: guide/campaigns.md
      - Your own robot: guide/own-robot.md
      - Laws, Generalized Jacobian, workspace: guide/laws.md
      - Disturbances and sensors: guide/disturbances.md
      - Compensation: guide/compensation.md
      - Free flying: guide/free-flying.md
      - Catching a tumbling object: guide/capture.md
      - The model and the paper's open choices: guide/model.md
      - Notebooks and the 3D view: guide/notebooks.md
  - Notebooks:
      - Reproduce the paper: notebooks/reproduce_paper.ipynb
      - Explore: notebooks/explore.ipynb
      - Your own robot: notebooks/own_robot.ipynb
      - Compare the laws: notebooks/compare_laws.ipynb
      - Disturbances: notebooks/disturbances.ipynb
      - Catch a tumbling box: notebooks/capture.ipynb
  - Studies:
      - The laws compared: studies/laws/README.md
      - The base held by wheels: studies/free_flying/README.md
      - Detumbling a held box: studies/detumble/README.md
      - Disturbance studies: studies/disturbances/README.md
      - Encoders: studies/disturbances/encoders/README.md
      - Measurement delay: studies/disturbances/delay/README.md
      - Delay, 60 seeds: studies/disturbances/delay_seeds/README.md
      - Unknown payload: studies/disturbances/payload/README.md
      - Star tracker: studies/disturbances/base_attitude/README.md
      - Gyro: studies/disturbances/base_rate/README.md
      - Identifying a payload: studies/identification/README.md
      - The identified model on the circle: studies/identification/tracking/README.md
      - Catching a tumbling box: studies/capture/README.md
      - Capture, the noise scaled: studies/capture/noise_scale/README.md
  - Reference:
      - Configuration: reference/configuration.md
      - Python API: reference/api.md
  - Development:
      - Extending: extending.md
      - Architecture: architecture.md
      - Benchmarks: benchmarks.md
      - Benchmark records:
          - Speed: benchmarks/RESULTS.md
          - Campaign throughput: benchmarks/RESULTS_sweep.md
          - The laws' cost per tick: benchmarks/RESULTS_laws.md
          - Planning: benchmarks/RESULTS_plan.md
          - Other measurements: benchmarks/README.md
      - Changelog: CHANGELOG.md
