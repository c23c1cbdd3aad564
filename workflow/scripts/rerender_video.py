"""The MP4 of an edit's camera path (issue 12) from its frames' PNGs, with imageio-ffmpeg at the path's fps."""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import atomic_path
from hybridscene.core.image_io import read_photo
from hybridscene.render.simulate import RerenderParams as Params

log = logging.getLogger(__name__)


def main(frames: list, edit: str, video: str, params: Params) -> None:
    """``frames`` (PNG paths, in order) -> ``video`` (H.264 MP4, even width and height)."""
    from hybridscene.render.edits import load_edit

    try:
        import imageio_ffmpeg
    except ImportError:
        raise PipelineError("imageio-ffmpeg is not installed: no MP4 (the PNG frames are written)", video) from None
    fps = int(load_edit(edit).cameras.get("path", {}).get("fps", 12))
    first = read_photo(frames[0])
    h, w = first.shape[0] // 2 * 2, first.shape[1] // 2 * 2
    with atomic_path(video) as tmp:
        writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, macro_block_size=2, output_params=["-f", "mp4"])
        writer.send(None)
        for p in frames:
            writer.send(np.ascontiguousarray(read_photo(p)[:h, :w]))
        writer.close()
    log.info("%d frames at %d fps -> %s", len(frames), fps, video)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("edit",), outputs=("video",), extra=("frames",))
