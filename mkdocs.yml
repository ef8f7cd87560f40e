# The API reference, generated from the docstrings: `mkdocs build --strict` (CI) or
# `mkdocs serve`; needs the docs extra (pip install -e ".[docs]").
site_name: smoothik
site_description: Hierarchical inverse kinematics with progressive Cartesian inequality constraints
docs_dir: docs
site_dir: site
theme:
  name: mkdocs
nav:
  - Home: index.md
  - API reference:
      - IK and results: api/ik.md
      - Robots: api/robot.md
      - Tasks and levels: api/tasks.md
      - Obstacles: api/obstacles.md
      - Observers: api/observers.md
      - Viewer: api/viz.md
      - Hierarchy solver: api/hierarchy.md
      - Scenes: api/scenes.md
      - Batches and sweeps: api/batch.md
      - Errors: api/errors.md
# docs/design.md (the design notes) is linked from index.md and built as a page of its own
# when it is there; it is not in the nav, so the build neither needs it nor fails on the
# links it makes to the rest of the repository (source files, the README): those are reported,
# not errors.
validation:
  nav:
    omitted_files: info
    not_found: warn
    absolute_links: info
  links:
    not_found: info
    anchors: info
    absolute_links: info
    unrecognized_links: info
exclude_docs: |
  *.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/griffe_roles.py:SphinxRolesAsCode
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
markdown_extensions:
  - toc:
      permalink: true
