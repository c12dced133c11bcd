# The documentation site: `mkdocs serve` (live preview on 127.0.0.1:8000), `mkdocs build --strict`
# (what CI runs, in tests/unit/test_docs_build.py). Dependencies: `pip install -e '.[docs]'`.
# The navigation lives in docs/.nav.yml (mkdocs-awesome-nav): a page added under docs/ appears
# without editing this file.
site_name: cascadesweep
site_description: >-
  Behavioural cascades (avalanches) in collective motion: Numba Vicsek kernels with a perturbed
  leader, Dask sweeps into Zarr, scaling analysis, MLflow tracking.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/weather-sunny, name: Light mode}

hooks:
  - docs/_hooks/cli_reference.py

plugins:
  - search
  - awesome-nav
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions:
              - docs/_hooks/griffe_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
