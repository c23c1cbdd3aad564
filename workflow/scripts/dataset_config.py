"""Write one configuration of the synthetic training dataset: a scene description YAML (data.dataset).

The configuration depends only on the dataset's parameters and its name (train_<n> / eval_<n>), so that
raising ``count`` adds configurations and leaves the others as they were.
"""

import logging
from pathlib import Path

import yaml
from hybridscene.core import stage
from hybridscene.core.files import atomic_path
from hybridscene.data.dataset import DatasetParams as Params
from hybridscene.data.dataset import make_configuration

log = logging.getLogger(__name__)


def main(configuration: str, name: str, dataset: str, params: Params) -> None:
    """Write ``configuration`` (YAML), the configuration ``name`` of ``dataset``."""
    config = make_configuration(params, name, dataset)
    info = config["dataset"]
    log.info("%s/%s: %s split, base room %s, %d objects, lights %s, environment %s, %d views %dx%d at %d spp",
             dataset, name, info["split"], info["base_room"], len(config["objects"]),
             [light["type"] for light in config["lights"]],
             "with sun" if "sun_direction" in config["environment"] else "overcast", params.views, params.width,
             params.height, params.spp)
    with atomic_path(configuration) as tmp:
        Path(tmp).write_text(yaml.safe_dump(config, sort_keys=False))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=(), outputs=("configuration",), extra=("name", "dataset"))
