# pre-commit hooks of gltf-framecull: https://pre-commit.com
# Both read options from .gltf-framecull.toml or [tool.gltf-framecull] in pyproject.toml.
- id: gltf-framecull
  name: gltf-framecull (cull animation keyframes in place)
  description: Rewrites staged .glb / .gltf files in place; files already processed with the same settings are left as they are.
  entry: gltf-framecull --in-place
  language: python
  files: \.(glb|gltf)$
  require_serial: true
- id: gltf-framecull-check
  name: gltf-framecull check (fail on files that would change)
  description: Changes nothing; fails listing the .glb / .gltf files that gltf-framecull --in-place would change.
  entry: gltf-framecull --check
  language: python
  files: \.(glb|gltf)$
  require_serial: true
