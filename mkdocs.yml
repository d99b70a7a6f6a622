site_name: reorient
site_description: Zero-angular-momentum reorientation planner for free-floating robots (CasADi + IPOPT direct collocation)
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  tools/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/weather-sunny, name: Light mode}

hooks:
  - docs/tools/hooks.py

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
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions:
              - docs/tools/sphinx_roles.py:SphinxRoles
            members_order: source
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: false
            separate_signature: true
            signature_crossrefs: true
            show_symbol_type_heading: true
            filters: ["!^_"]
            merge_init_into_class: true
            docstring_section_style: table
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Robots and URDF: robots.md
  - Scenarios: scenarios.md
  - Falls and jumps: falls.md
  - Commands: commands.md
  - Plan files and exports: plan-files.md
  - On the robot: on-the-robot.md
  - The thesis's methods: baselines.md
  - Performance: performance.md
  - How it works: how-it-works.md
  - Python: python.md
  - API reference:
      - Overview: api/index.md
      - Problem and scenarios: api/problem.md
      - Solving: api/solve.md
      - Checking: api/check.md
      - Results and plans: api/plan.md
      - Methods and warm starts: api/methods.md
      - Robots: api/model.md
