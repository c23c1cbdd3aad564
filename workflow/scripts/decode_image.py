"""Decode one 8-bit sRGB image to linear float32 RGB (EXR): the colour entrance of the pipeline."""

import logging
from hybridscene.core import stage
from hybridscene.core.colour import DecodeParams as Params
from hybridscene.core.colour import decode_8bit
from hybridscene.core.image_io import read_photo, write_rgb

log = logging.getLogger(__name__)


def main(image: str, linear: str, params: Params) -> None:
    """``image`` (8-bit, (H, W, 3)) -> ``linear`` EXR with channels R, G, B (linear, float32)."""
    rgb = decode_8bit(read_photo(image), params.transfer)
    log.info("%s decoded with %s transfer", image, params.transfer)
    write_rgb(linear, rgb)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("image",), outputs=("linear",))
