site_name: safelang
site_description: Robot safety constraints from natural language, kept by a Hamilton-Jacobi safety filter
repo_url: https://github.com/safelang/safelang
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Running experiments: running.md
  - On a robot: robot.md
  - Safety: safety.md
  - Real bases: real-bases.md
  - HJI solver and neural value: solver.md
  - Planners: planners.md
  - The paper's studies: studies.md
  - Benchmarks: benchmarks.md
  - Design (contributors): design.md
  - API reference: api.md
markdown_extensions:
  - tables
  - admonition
  - toc: {permalink: true}
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 3
            docstring_style: google
            docstring_options: {warn_unknown_params: false, warn_missing_types: false}
            members_order: source
            filters: ["!^_"]
