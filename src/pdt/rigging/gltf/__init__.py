"""glTF 2.0 skins: read (`read_gltf_skin`), write (`write_glb`) and validate (`validate_glb`).

Every reader checks what it reads and raises `PdtError` (one line, naming the file and the
problem) for a file it cannot use; the writer goes through `atomic_write`.

glTF is parsed here by hand (JSON chunk + BIN chunk, accessors, node graph) rather than via
trimesh: trimesh 5.2 loads a skinned .glb as plain geometry (one per primitive, node
transforms applied) and exposes neither the skins, the inverse bind matrices nor the
JOINTS_0 / WEIGHTS_0 attributes; pygltflib is not a dependency and would only give us the
JSON, not typed arrays. The subset we need (GLB and .gltf with data-uri or external buffers,
strided accessors, normalised integer weights, TRS/matrix nodes) is small; sparse accessors
and compressed geometry (Draco, meshopt) are rejected with a clear error.
"""

from pdt.rigging.gltf.read import read_gltf_skin
from pdt.rigging.gltf.validate import validate_glb
from pdt.rigging.gltf.write import write_glb

__all__ = ["read_gltf_skin", "write_glb", "validate_glb"]
