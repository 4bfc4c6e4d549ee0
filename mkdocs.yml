site_name: etmpc
site_description: Learning-aided event-triggered model predictive control (LSSVR compensator, ISS bounds, Clarabel MPC)
docs_dir: docs
exclude_docs: |
  /_ext/
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false  # no Google Fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - content.code.copy
    - search.suggest

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - How it works: guide/concepts.md
      - The compensator: guide/compensator.md
      - Bounds and triggers: guide/triggers.md
      - The MPC: guide/mpc.md
      - The closed loop: guide/closed-loop.md
      - Your own system: guide/your-system.md
      - "A 4-state system: the cart-pole": guide/cartpole.md
      - Experiments: guide/experiments.md
  - Examples: examples.md
  - API reference:
      - api/index.md
      - Compensator: api/lssvr.md
      - Bounds and triggers: api/bounds.md
      - MPC: api/mpc.md
      - Systems: api/systems.md
      - Closed loop: api/closedloop.md
      - Plots: api/plot.md
      - Experiments: api/experiments.md
      - Errors: api/errors.md
      - Command line: api/cli.md
  - Design: design.md
  - Performance:
      - performance.md
      - Method notes: performance-notes.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - footnotes
  - def_list
  - toc:
      permalink: true
      slugify: !!python/object/apply:pymdownx.slugs.slugify
        kwds:
          case: lower
  - pymdownx.tabbed:
      alternate_style: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      pygments_lang_class: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

hooks:
  - docs/_ext/hooks.py

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # No `paths`: griffe finds the installed etmpc on sys.path (the editable install's
          # python/ folder, or site-packages after `pip install .`), where the compiled _core is.
          options:
            docstring_style: numpy
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            scoped_crossrefs: true
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            merge_init_into_class: true
            members_order: source
            docstring_section_style: table
            show_if_no_docstring: true
            filters: ["!^_"]
            heading_level: 2
            extensions:
              - docs/_ext/griffe_etmpc.py:EtmpcDocs
