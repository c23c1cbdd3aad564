"""The training set's mean material maps: the constant baseline of the material evaluation (issue 11, part 4).

Per map (diffuse RGB, specular RGB, roughness), the mean over every valid pixel of every view of the dataset's
training configurations (``<dataset>/<config>/capture/gt/<view>.exr``), each pixel counted once: the constant
that minimizes the training set's MSE.
"""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_ground_truth
from hybridscene.core.params import NoParams as Params
from hybridscene.eval.material_metrics import MeanMaps

log = logging.getLogger(__name__)


def main(dataset: str, configurations: list[str] | str, means: str, params: Params) -> None:
    """The true views of ``<dataset>/<config>`` for each of ``configurations`` (a list, or comma-separated) ->
    ``means`` (JSON {"diffuse": [3], "specular": [3], "roughness", "pixels", "views", "configurations"}, linear)."""
    if isinstance(configurations, str):
        configurations = [c for c in configurations.split(",") if c]
    acc = MeanMaps()
    for i, config in enumerate(configurations):
        gt = Path(dataset) / config / "capture" / "gt"
        for cam in load_cameras(gt / "cameras.json"):
            truth = read_ground_truth(gt / f"{cam.name}.exr", cam)
            acc.add(truth, truth.valid)
        if (i + 1) % 10 == 0 or i + 1 == len(configurations):
            log.info("%d / %d configurations, %d views", i + 1, len(configurations), acc.views)
    out = acc.result()
    log.info("mean over %d pixels of %d views: diffuse %s, specular %s, roughness %.4f", out["pixels"], out["views"],
             [round(v, 4) for v in out["diffuse"]], [round(v, 4) for v in out["specular"]], out["roughness"])
    write_json(means, {**out, "configurations": list(configurations), "dataset": str(dataset)})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("dataset",), outputs=("means",), extra=("configurations",))
