site_name: armctl
site_description: Put the tip of a small servo arm where you say, safely and fast.
docs_dir: docs
site_dir: .site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Setup: setup.md
  - Teleoperation and recording: teleop-and-recording.md
  - LeRobot datasets: datasets.md
  - Safety: safety.md
  - Geometry: geometry.md
  - Config reference: config-reference.md
  - Physics: physics.md
  - Arms on the network: remote.md
  - Live view: live-view.md
  - Security: security.md
  - Architecture: architecture.md
  - Benchmarks: benchmarks.md
  - Development: development.md
