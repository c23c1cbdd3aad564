"""Prepare a Mitsuba XML scene for capture: check that it loads, list its BSDFs, write the true cameras.

The camera rig comes from the description's ``camera_rig`` section (the same rig as the toy scene).
"""

import logging

from hybridscene.core import stage
from hybridscene.core.cameras import save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.params import NoParams as Params
from hybridscene.data.camera_rig import toy_cameras, view_names
from hybridscene.data.scenes import resolve_description

log = logging.getLogger(__name__)


def main(description: str, cameras: str, views: str, bsdfs: str, params: Params) -> None:
    """Write the true ``cameras`` (all views), ``views`` ({"train", "heldout"}) and ``bsdfs`` (inventory)."""
    from hybridscene.render.materials import bsdf_kind, spatially_uniform_parameters
    from hybridscene.render.scene import load_scene_file
    from hybridscene.render.variant import use_mitsuba

    desc = resolve_description(description, None)
    if not desc.get("mitsuba_xml"):
        raise PipelineError("scene description has no 'mitsuba_xml'", description)
    scene = load_scene_file(desc["mitsuba_xml"])
    mi = use_mitsuba()
    inventory = []
    for shape in scene.shapes():
        bsdf = shape.bsdf()
        kind = bsdf_kind(bsdf)[0] if bsdf is not None else "none"
        known = bsdf is not None and spatially_uniform_parameters(bsdf) is not None
        inventory.append({"shape": shape.id(), "bsdf": kind, "maps_to_project_brdf": known,
                          "emitter": shape.is_emitter()})
        if not known and not shape.is_emitter():
            log.warning("shape %s: BSDF %s has no ground truth in the project's parameters (marked unknown)",
                        shape.id(), kind)
    log.info("%d shapes: %s", len(inventory), ", ".join(f"{i['shape']}={i['bsdf']}" for i in inventory))
    cams = toy_cameras(desc)
    save_cameras(cameras, cams)
    train, heldout = view_names(desc)
    write_json(views, {"train": train, "heldout": heldout})
    write_json(bsdfs, {"variant": mi.variant(), "shapes": inventory})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description",), outputs=("cameras", "views", "bsdfs"))
