"""The method section of results.md: the commands, what is measured (animation bytes as
stored) and how the peers' outputs are mapped back."""

from __future__ import annotations

METHOD = """\
Every tool runs as its own process, one after another, on the same input, writing a `.glb`
(also for `.gltf` inputs, so that no tool is charged for base64 data URIs or credited for
external files). Before the measured runs each tool ran once on the smallest input (not
counted), so that no tool pays for a cold disk cache. The commands, gltf-framecull run by
the bench's own Python (`python -P -m gltf_framecull`, the package the bench measures with,
byte-compiled first as a wheel install does;
each with `--json`, whose summary gives the error it reports), the peers from
`bench/node_modules/.bin`:

- `gltf-framecull IN OUT` (default: `--max-error-rel 0.001`), `gltf-framecull IN OUT --keep 0.5`
- `gltf-framecull IN OUT --max-error E_rs`, where E_rs is the max vertex error measured below
  on gltf-transform resample's output of the same file (target a)
- `gltf-framecull IN OUT --compress meshopt` (the default bound, EXT_meshopt_compression) and
  `gltf-framecull IN OUT --compress meshopt --max-error-rel E_cc/10`, where E_cc is the max
  vertex error measured below on `gltfpack -cc`'s output of the same file, as a fraction of
  the model size (target m); and `gltf-framecull IN OUT --compress meshopt-khr
  --max-error-rel E_cc/10` (KHR_meshopt_compression, version 1 of the vertex codec) against
  `gltfpack -i IN -o OUT -cc -ce khr` (the same with gltfpack's KHR output), reported as (p)
- `gltf-transform resample IN OUT` (default tolerance), `gltf-transform quantize IN OUT`
  (KHR_mesh_quantization on the vertex data; the animation as it was), `gltf-transform
  meshopt IN OUT` (quantized, and EXT_meshopt_compression, its animation data through the
  extension's filters)
- `gltfpack -i IN -o OUT` (quantized: KHR_mesh_quantization, animation keys resampled and
  quantized), `gltfpack -i IN -o OUT -noq`, `gltfpack -i IN -o OUT -cc` (quantized and
  EXT_meshopt_compression at its higher compression level)

Measured per output: **keys** = the input-accessor counts summed over every sampler of every
animation; **anim bytes** = the animation data as stored: the accessors used as sampler
input or output, each counted once, and of each accessor, its elements and its sparse
indices and values: as the **compressed** byteLength of its bufferView's
EXT_meshopt_compression or KHR_meshopt_compression extension when that bufferView carries
one (a compressed bufferView shared by several such accessors counted once), otherwise as
count × element size (the decoded size, as stored uncompressed); **file bytes** = the size
of the file as written, plus any external buffer file; **wall s** = wall time of the whole
process, from spawn to exit, for gltf-framecull (default), gltf-transform resample and
gltfpack (the rows the time targets compare) the shortest of 5 runs: each one's first run,
then 4 rounds of one more run of each of the three, taking turns, so that they meet the same
moments of the machine, whose speed drifts from minute to minute; for the other rows one
run; **peak MiB** = its peak resident set size (`wait4` rusage; of 5 runs, the largest),
both taken by a bare Python launcher, so that the benchmark's own memory is not
counted in the child's; **max error** = the largest distance of a probe point (skinned
vertices, rigid vertices under animated nodes, virtual points around bare animated nodes;
`gltf_framecull.measure.probes`) between the original and the output, at every frame time of
the original and every midpoint between frames, over all animations, in scene units and as %
of the model size (the rest bounding-box diagonal); **reports** (notes of gltf-framecull's
rows) = the max vertex error gltf-framecull itself reports; **strict error**
(gltf-framecull's default and `--compress meshopt` outputs) = the same error re-measured by
independent code, `tests/reference.py`'s `vertex_error` (its own GLB and accessor decoding,
meshoptimizer's decoder for compressed bufferViews, scipy's Slerp, the spec's Hermite
formula, its own forward kinematics, morphing and skinning; no gltf_framecull code), on
**every vertex** of every mesh node, at 8 evenly spaced times in every frame interval of the
original (¹: in every 4th interval only), played both as the spec says and, where rotation
keys are not unit (16-bit keys), as three.js plays them (its slerpFlat and Matrix4.compose
of the keys as stored, written from three.js's source and checked against three.js), the
larger; the largest over the animations, as % of the model size: the number the README
quotes.

- Every output is read by gltf-framecull's reader, which decodes meshopt-compressed
  bufferViews (meshoptimizer's decoder, its filters included) and dequantizes normalized
  integer keys as the spec says.
- gltf-framecull's outputs keep node and animation order and are measured with the library's
  own `metrics.vertex_error`.
- The peers may renumber or drop nodes, move meshes, quantize, and resample (gltfpack: 30 Hz,
  clip ends rounded up to the 30 Hz grid). Their outputs are mapped back: animations by name
  (k-th of a name to k-th of that name), nodes by name and nearest named ancestor (then by
  name alone, by position in the skins' joint lists, and by index when the node count is
  unchanged); the morph weights of a mesh the output moved to a new unnamed node (gltfpack
  and gltf-transform quantize do, for quantized meshes of animated nodes) go to the one
  original node whose mesh has as many targets. The **original's** skeleton, meshes,
  weights and inverse bind matrices are then posed by the output's local transforms of those
  nodes (the output's rest values, overridden by the output's animation channels, sampled
  with `animation.sample`) and compared with the original's own animation, on the original's
  probe points, at the original's frame times and midpoints. A node whose transform holds a
  mesh's dequantization (an output node with integer positions in its mesh, no children and
  no animated translation, rotation or scale, as gltf-transform quantize writes a static mesh
  node; the original's node not animated either) keeps the original's rest transform. This is
  the animation error only: the geometry error of vertex quantization is **not** included.
  The same mapped measurement applied to gltf-framecull's default and `--compress meshopt`
  outputs is compared with `vertex_error` below as a check of the mapping.
- "clip span changed" notes: the output's first/last key time differs from the original's
  by more than 0.1 ms (the error is still measured over the original's span).
- STEP samplers jump at their key times, and the error is measured exactly at the original's
  key times: an output whose STEP key times are a float rounding later (gltfpack writes its
  30 Hz times k/30 as float32) shows the previous step there, and that counts as a full-step
  error, although in playback it lasts only that rounding. This is what gltfpack's error on
  gltf_simple_skin_step.gltf is.
- Target (b) needs the library's internals (`plan.planner.plan_animation`,
  `plan.state.Geometry`); if they change, the DP section reports the exception instead of numbers.
  It compares the selection with the kept frames' own values (`--exact-keys`), the problem
  the DP solves; the default's fitted keys meet the bound with fewer frames than that optimum.
- Target (f): the reported and the strict error count as equal within 1e-7 of the model size
  (float32 rounding).
"""
