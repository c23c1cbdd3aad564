"""The edited scene as a Mitsuba 3 XML file with its mesh (OBJ + MTL, Blender opens it), the atlas as linear EXR
textures (and an sRGB diffuse PNG), the objects' files and environment map (issue 12). Camera: the edit's first
view; integrator and spp: the chosen settings of that view (hybridscene.render.simulate)."""

import logging

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.image_io import read_atlas
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.toy_scene import description_lights as lights_of
from hybridscene.render.simulate import RerenderParams as Params

log = logging.getLogger(__name__)


def main(mesh: str, atlas: str, cameras: str, edit: str, scene: str, description: str | None,
         params: Params) -> None:
    """Write ``scene``/scene.xml and its files for ``edit`` of the asset ``mesh`` + ``atlas``."""
    from hybridscene.render.edits import edit_cameras, load_edit, write_scene_xml
    from hybridscene.render.simulate import pilot_settings, prepare_edit

    e = load_edit(edit)
    cams = edit_cameras(e, load_cameras(cameras))
    m = read_ply(mesh)
    prep = prepare_edit(m, read_atlas(atlas).as_dict(), e, lights_of(description), cams, params)
    settings = pilot_settings(prep.scene, cams[0], prep.settings, params, prep.facts, e.exposure_ev)
    integ = settings.integrator if not settings.black else {"type": "direct"}
    xml = write_scene_xml(scene, m, prep.atlas, params.a_min, e, prep.lights, prep.environment, prep.constant,
                          cams[0], integ, max(settings.spp, 1), settings.sampler)
    log.info("wrote %s (%s, %d spp, %s sampler)", xml, integ, settings.spp, settings.sampler)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "atlas", "cameras", "edit"), outputs=("scene",),
                  extra=("description",))
