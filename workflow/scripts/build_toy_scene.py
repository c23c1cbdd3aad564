"""Build the toy scene from its description: ground-truth mesh, material atlas, true cameras, view split."""

import logging
import time

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import MaterialAtlas, write_atlas
from hybridscene.core.mesh_io import write_ply
from hybridscene.data.camera_rig import toy_cameras, view_names
from hybridscene.data.scenes import resolve_description
from hybridscene.data.toy_scene import ToyBuildParams as Params
from hybridscene.data.toy_scene import build_toy_scene, face_material_data, part_material_classes

log = logging.getLogger(__name__)


def main(description: str, mesh: str, atlas: str, cameras: str, views: str, params: Params) -> None:
    """Write the mesh (PLY with s t; face properties bsdf_id = part index, material_class; see
    data.toy_scene.face_material_data), atlas (EXR diffuse.*, specular.*, roughness.Y), cameras.json and views."""
    desc = resolve_description(description, None)
    if params.n_views > 0:
        desc.setdefault("camera_rig", {})["n_views"] = params.n_views
        log.info("n_views %d from the stage parameters (description: overridden)", params.n_views)
    if params.atlas_resolution > 0:
        desc.setdefault("atlas", {})["resolution"] = params.atlas_resolution
    start = time.perf_counter()
    try:
        scene = build_toy_scene(desc, params.seed)
    except PipelineError as e:
        raise PipelineError(e.problem, description) from None
    log.info("built %d vertices, %d faces, %d charts (room texel density %.0f px/m) in %.1f s",
             len(scene.mesh.vertices), len(scene.mesh.faces), len(scene.charts), scene.texel_density,
             time.perf_counter() - start)
    classes = part_material_classes(scene, params)
    for part in scene.parts:
        log.info("part %-15s %5d faces, material %s, class %s (texture contrast %.3f)", part,
                 int(np.sum(scene.face_part == scene.parts.index(part))), scene.materials[part],
                 classes[part]["material_class"], classes[part]["texture_contrast"])
    scene.mesh.face_data = face_material_data(scene, params)
    write_ply(mesh, scene.mesh)
    write_atlas(atlas, MaterialAtlas(**scene.atlas))
    cams = toy_cameras(desc)
    save_cameras(cameras, cams)
    train, heldout = view_names(desc)
    log.info("%d views: %d train, %d held out (%s)", len(cams), len(train), len(heldout), ", ".join(heldout))
    write_json(views, {"train": train, "heldout": heldout})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description",), outputs=("mesh", "atlas", "cameras", "views"))
