"""Import one photo: decode (EXIF orientation honoured), crop/resize to the dominant resolution, write PNG."""

import logging
from hybridscene.core import stage
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json
from hybridscene.core.image_io import read_photo, write_photo
from hybridscene.core.params import NoParams as Params
from hybridscene.data.photos import fit_to_size

log = logging.getLogger(__name__)


def main(plan: str, image: str, view: str, params: Params) -> None:
    """Read the source photo of ``view`` named in ``plan`` and write it, resized, to ``image`` (8-bit sRGB PNG)."""
    p = read_json(plan)
    if view not in p["sources"]:
        raise PipelineError(f"view {view!r} is not in the photo plan", plan)
    photo = read_photo(p["sources"][view])
    out = fit_to_size(photo, p["width"], p["height"])
    log.info("%s: %dx%d -> %dx%d", p["sources"][view], photo.shape[1], photo.shape[0], out.shape[1], out.shape[0])
    write_photo(image, out)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("plan",), outputs=("image",), extra=("view",))
