"""Re-render the recovered asset with an edit at one of its views (issue 12): linear EXR, sRGB PNG, the decision.

Inspects the edited scene and renders only what it calls for (hybridscene.render.simulate: integrator, path depth,
samples, dropped emitters), then writes ``exr`` (R G B linear radiance), ``png`` (sRGB at the edit's exposure)
and ``info`` (JSON: the settings, the reasons, the facts, seconds).
"""

import logging

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_atlas, write_photo, write_rgb
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.toy_scene import description_lights as lights_of
from hybridscene.render.simulate import RerenderParams as Params

log = logging.getLogger(__name__)


def main(mesh: str, atlas: str, cameras: str, edit: str, exr: str, png: str, info: str, view: str,
         description: str | None, params: Params) -> None:
    """Render view ``view`` of ``edit`` (config/edits/<edit>.yaml) of the asset ``mesh`` + ``atlas``."""
    import numpy as np
    from hybridscene.render.edits import edit_cameras, load_edit
    from hybridscene.render.simulate import display, pilot_settings, prepare_edit, render_view

    e = load_edit(edit)
    cams = edit_cameras(e, load_cameras(cameras))
    found = [c for c in cams if c.name == view]
    if not found:
        raise PipelineError(f"no view {view!r} in the edit (views: {[c.name for c in cams]})", edit)
    cam = found[0]
    m = read_ply(mesh)
    if m.faces is None or m.uv is None:
        raise PipelineError("mesh needs faces and s t texture coordinates", mesh)
    prep = prepare_edit(m, read_atlas(atlas).as_dict(), e, lights_of(description), cams, params)
    settings = pilot_settings(prep.scene, cam, prep.settings, params, prep.facts, e.exposure_ev)
    index = [c.name for c in cams].index(view)
    img, seconds = render_view(prep.scene, cam, settings, params.seed + index, params.denoise_quality)
    log.info("%s/%s: %s, %d spp, %.1f s", e.path.stem, view, settings.integrator, settings.spp, seconds["total"])
    write_rgb(exr, img)
    write_photo(png, np.round(display(img, e.exposure_ev) * 255).astype(np.uint8))
    write_json(info, {"edit": str(edit), "view": view, "width": cam.width, "height": cam.height,
                      "settings": settings.summary(), "facts": prep.facts, "notes": prep.notes, "seconds": seconds,
                      "mean_radiance": float(img.mean())})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "atlas", "cameras", "edit"), outputs=("exr", "png", "info"),
                  extra=("view", "description"))
