# The documentation site: `mkdocs build --strict` (extra `docs`), served from `site/`.
# Pages under docs/content/ are written by hand; the env pages, the gallery, the paper
# reproduction, the leaderboards, the instructor's guide and the API reference are
# generated at build time by docs/gen/hooks.py from the code and results/.
site_name: amr-gym
site_description: AMRTrack, a Gymnasium benchmark of a camera-guided line-following robot
docs_dir: docs/content
site_dir: site
strict: true
hooks:
  - docs/gen/hooks.py
theme:
  name: material
  font: false  # no Google Fonts: the site makes no request outside itself
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
    - search.highlight
  palette:
    scheme: default
    primary: blue grey
extra_css:
  - stylesheets/extra.css
extra_javascript:
  - javascripts/tablesort.js
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - docs/gen/griffe_roles.py:ReSTRoles
            members_order: source
            filters: ["!^_"]
            show_source: false
            show_root_heading: false
            show_submodules: false
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
