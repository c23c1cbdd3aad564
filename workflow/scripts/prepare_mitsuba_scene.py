"""Prepare a Mitsuba XML scene for capture: check that it loads, list its BSDFs with their material classes,
write the true cameras and the ground-truth mesh.

The camera rig comes from the description's ``camera_rig`` section (the same rig as the toy scene). The
ground-truth mesh holds every shape but the emitters, as world-space triangles
(:mod:`hybridscene.render.shape_mesh`), with the face properties ``bsdf_id`` (index of the shape's entry in
``bsdfs.json``'s "shapes") and ``material_class`` (index into :data:`hybridscene.core.material_classes.
MATERIAL_CLASSES`).
"""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.material_classes import MATERIAL_CLASSES, class_index
from hybridscene.core.material_classes import GroundTruthParams as Params
from hybridscene.core.mesh_io import Mesh, write_ply
from hybridscene.data.camera_rig import toy_cameras, view_names
from hybridscene.data.scenes import resolve_description

log = logging.getLogger(__name__)


def main(description: str, cameras: str, views: str, bsdfs: str, gt_mesh: str, params: Params) -> None:
    """Write the true ``cameras`` (all views), ``views`` ({"train", "heldout"}), ``bsdfs`` (inventory: one
    entry per shape with its BSDF, material class, texture contrast and whether it is in the GT mesh) and
    ``gt_mesh`` (PLY with the face properties bsdf_id and material_class)."""
    from hybridscene.render.materials import bsdf_kind, bsdf_material_class, spatially_uniform_parameters
    from hybridscene.render.scene import load_scene_file
    from hybridscene.render.shape_mesh import shape_triangles
    from hybridscene.render.variant import use_mitsuba

    desc = resolve_description(description, None)
    if not desc.get("mitsuba_xml"):
        raise PipelineError("scene description has no 'mitsuba_xml'", description)
    scene = load_scene_file(desc["mitsuba_xml"])
    mi = use_mitsuba()
    inventory, verts, faces, bsdf_ids, classes = [], [], [], [], []
    n_verts = 0
    # By id: Mitsuba's loader runs in parallel, and the order of scene.shapes() varies between loads.
    for i, shape in enumerate(sorted(scene.shapes(), key=lambda s: s.id())):
        bsdf = shape.bsdf()
        kind = bsdf_kind(bsdf)[0] if bsdf is not None else "none"
        known = bsdf is not None and spatially_uniform_parameters(bsdf) is not None
        cls, contrast = bsdf_material_class(bsdf, params) if bsdf is not None else ("other", None)
        entry = {"shape": shape.id(), "bsdf": kind, "maps_to_project_brdf": known, "emitter": shape.is_emitter(),
                 "material_class": cls, "texture_contrast": None if contrast is None else round(contrast, 6),
                 "in_gt_mesh": not shape.is_emitter(), "gt_faces": 0}
        if not known and not shape.is_emitter():
            log.warning("shape %s: BSDF %s has no ground truth in the project's parameters (marked unknown)",
                        shape.id(), kind)
        if not shape.is_emitter():
            v, f = shape_triangles(shape, params.tessellation_max_error_m)
            verts.append(v)
            faces.append(f + n_verts)
            n_verts += len(v)
            bsdf_ids.append(np.full(len(f), i))
            classes.append(np.full(len(f), class_index(cls)))
            entry["gt_faces"] = len(f)
        inventory.append(entry)
    log.info("%d shapes: %s", len(inventory), ", ".join(
        f"{e['shape']}={e['bsdf']} ({e['material_class']}{', emitter: not in the GT mesh' if e['emitter'] else ''})"
        for e in inventory))
    if not faces:
        raise PipelineError("the scene has no shape that is not an emitter (no ground-truth surface)",
                            desc["mitsuba_xml"])
    mesh = Mesh(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32),
                face_data={"bsdf_id": np.concatenate(bsdf_ids), "material_class": np.concatenate(classes)})
    log.info("ground-truth mesh: %d vertices, %d faces (analytic shapes within %.2g m)", len(mesh.vertices),
             len(mesh.faces), params.tessellation_max_error_m)
    cams = toy_cameras(desc)
    save_cameras(cameras, cams)
    train, heldout = view_names(desc)
    write_json(views, {"train": train, "heldout": heldout})
    write_json(bsdfs, {"variant": mi.variant(), "material_classes": list(MATERIAL_CLASSES), "shapes": inventory})
    write_ply(gt_mesh, mesh)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description",), outputs=("cameras", "views", "bsdfs", "gt_mesh"))
