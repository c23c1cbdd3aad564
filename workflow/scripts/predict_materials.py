"""Per-view material maps (diffuse, specular, roughness) from the trained networks, with a PNG preview."""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.colour import encode_8bit
from hybridscene.core.image_io import read_rgb, read_statistics, write_material_view, write_photo
from hybridscene.materials.inference import PredictParams as Params
from hybridscene.materials.inference import predict_view
from hybridscene.materials.training import load_weights

log = logging.getLogger(__name__)


def main(cameras: str, image: str, stats: str, network: str, maps: str, preview: str, view: str,
         params: Params) -> None:
    """``image`` (linear RGB EXR of ``view``) and ``stats`` (its material_stats EXR) through the networks of
    ``network`` (a weights file) -> ``maps`` (``diffuse.R/G/B specular.R/G/B roughness.Y valid``) and ``preview``
    (PNG: image, diffuse, specular, roughness side by side; 8-bit sRGB, the roughness as its grey value)."""
    from hybridscene.core.threads import torch_device

    cam = find_camera(load_cameras(cameras), view, cameras)[1]
    nets, net_params, info = load_weights(network, torch_device())
    rgb = read_rgb(image, cam)
    result, seconds = predict_view(nets, net_params, cam, rgb, read_statistics(stats, cam, geometry=True),
                                   scale=params.scale, precision=params.precision)
    log.info("%s: %s model (%s, trained %s of %s steps), %dx%d at scale %g in %.2f s on %s; %d pixels with maps",
             view, params.model, network, info.get("step"), info.get("total_steps"), cam.width, cam.height,
             params.scale, seconds, torch_device(), int(result.valid.sum()))
    write_material_view(maps, result)
    grey = np.repeat(np.round(np.clip(result.roughness, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=-1)
    write_photo(preview, np.concatenate([encode_8bit(rgb), encode_8bit(result.diffuse), encode_8bit(result.specular),
                                         grey], axis=1))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "image", "stats", "network"), outputs=("maps", "preview"),
                  extra=("view",))
