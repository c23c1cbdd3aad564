"""Plan the import of a folder of photos: view names, source files and the dominant resolution."""

import logging
from hybridscene.core import stage
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.data.photos import PhotoPlanParams as Params
from hybridscene.data.photos import check_photos, dominant_size, oriented_size
from hybridscene.data.scenes import photo_files, split_heldout

log = logging.getLogger(__name__)


def main(folder: str, plan: str, views: str, params: Params) -> None:
    """Write ``plan`` ({"width", "height", "sources": {view: path}}) and ``views`` ({"train", "heldout"})."""
    files = photo_files(folder)
    if len(files) < 3:
        raise PipelineError(f"need at least 3 photos, found {len(files)}", folder)
    check_photos(files, folder)
    sizes = [oriented_size(p) for p in files]
    width, height = dominant_size(sizes, params.long_edge)
    log.info("%d photos; dominant resolution %dx%d (long edge %d)", len(files), width, height, params.long_edge)
    train, heldout = split_heldout([p.stem for p in files], params.heldout, folder)
    write_json(plan, {"width": width, "height": height, "sources": {p.stem: str(p) for p in files}})
    write_json(views, {"train": train, "heldout": heldout})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("folder",), outputs=("plan", "views"))
