site_name: dcbf_zoo
site_description: Dense Contact Barrier Functions - datasets, training recipes, a model zoo and a MuJoCo safety filter for pushing through clutter.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false          # no Google Fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

nav:
  - Home: index.md
  - Install: install.md
  - Filter your robot: filter.md
  - The zoo: zoo.md
  - Train a barrier: train.md
  - Refine a barrier: refine.md
  - Bring your objects: objects.md
  - Contribute a dataset: datasets.md
  - Run on a cluster: cluster.md
  - Fast filtering and export (C++, ONNX): export.md
  - Explain a decision: explain.md
  - The clutter world: world.md
  - A real arm, the Panda: panda.md
  - Results:
      - The paper's benchmark: results/benchmark.md
      - Other objects, headings and cameras: results/generalisation.md
      - Household objects: results/household.md
  - Design notes: design.md
  - Develop and test: develop.md
  - API reference: api.md

# The result folders, one per kind of result (docs/rates/<variant>, docs/latency, docs/throughput,
# docs/physics, docs/examples/<example>, docs/families), are written by the commands that made them
# and read by code, cards and tests: they are part of the site as they are, linked from the pages,
# never in the navigation.
not_in_nav: |
  /rates/
  /latency/
  /throughput/
  /physics/
  /examples/
  /families/
exclude_docs: |
  *.jsonl
  *.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            members_order: source
            docstring_style: google
            show_signature_annotations: true
            filters: ["!^_"]
