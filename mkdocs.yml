site_name: ACTCRC toolchain
site_description: Adaptive computed-torque computed-reference control of robots with elastic joints, as compiled controllers
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false              # the system's fonts: no request to Google Fonts (offline, file://)
  features:
    - navigation.sections
    - content.code.copy
    - content.action.edit    # repo_url and edit_uri: set by the docs build (actcrc.docsite.repo_links)
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle:
        icon: material/brightness-7
        name: Switch to the dark palette
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle:
        icon: material/brightness-4
        name: Switch to the light palette
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
extra:
  # the offline plugin's polyfill slot (it skips its unpkg.com shim where an iframe-worker entry
  # exists): nothing from the network; search from file:// needs the site served
  polyfills: [javascripts/iframe-worker-none.js]
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-mml-chtml.js     # MathJax 3 served by the site itself (actcrc.docsite)
hooks:
  - actcrc/tutorial_pages.py   # a tutorial's captured output under each block, its script's link
plugins:
  - search
  - offline                # navigation and search from file:// (site/index.html opened as a file)
  - glightbox              # a figure opens full size on click (its script served by the site)
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            heading_level: 3
            preload_modules: [codegen]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
nav:
  - Getting started: index.md
  - Installation: installation.md
  - Tutorials:
      - A new planar plant: tutorials/planar-plant.md
      - A URDF arm with elastic joints: tutorials/urdf-arm.md
      - A path through waypoints: tutorials/waypoints.md
      - Export to a Cortex-M: tutorials/cortex-m.md
      - A sweep on a Dask cluster: tutorials/sweep.md
      - Tuning gains with Optuna: tutorials/tuning.md
  - Concepts:
      - The algorithms: concepts/algorithms.md
      - Conventions: conventions.md
      - Adding a variant: adding-a-variant.md
      - Friction: concepts/friction.md
      - Identification: concepts/identification.md
      - Files from others: concepts/untrusted-inputs.md
  - Reference:
      - Plant files: reference/plant-files.md
      - Sweep and tune files: reference/study-files.md
      - Run options: reference/run-options.md
      - Command line: reference/cli.md
      - Python API: reference/python.md
      - C API of the export: reference/c-api.md
      - Troubleshooting: reference/troubleshooting.md
  - Results:
      - Experiment report: experiments/report.md
      - Benchmarks: benchmarks.md
      - Tuning study: tuning/saturation_4_5.md
