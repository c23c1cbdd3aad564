"""Train the material networks on a synthetic dataset (resumable; progress in the log; weights, report, curves).

Training views: every view of the dataset's training configurations; validation views: ``validation_views`` of
its evaluation configurations (base rooms never trained on). A checkpoint next to the outputs
(``checkpoint.pt``) lets a killed run continue where it stopped: rerun the same command.
"""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.params import from_mapping
from hybridscene.materials.losses import LossParams
from hybridscene.materials.networks import NetworkParams
from hybridscene.materials.training import TrainParams as Params
from hybridscene.materials.training import dataset_views, train, validation_subset

log = logging.getLogger(__name__)


def main(weights: str, report: str, curves: str, dataset: str, train_configs: list, eval_configs: list,
         network: dict, loss: dict, model: str, params: Params, shipped: str = "") -> None:
    """Train ``model`` on the configurations ``train_configs`` of the folder ``dataset`` (``<config>/capture``
    and ``<config>/stats``), validate on ``eval_configs``; ``network`` and ``loss``: the config sections
    material_network and material_loss. Writes ``weights``, ``report`` and ``curves`` (one folder).
    ``shipped``: the model's shipped weights, the start when ``warm_start`` is on and there is no checkpoint."""
    out = Path(weights).parent
    if Path(report).parent != out or Path(curves).parent != out:
        raise ValueError("weights, report and curves must be in one folder (the checkpoint's)")
    net_params = from_mapping(NetworkParams, network, "material_network")
    loss_params = from_mapping(LossParams, loss, "material_loss")
    train_views = [v for c in train_configs for v in dataset_views(Path(dataset) / c)]
    val_views = validation_subset([v for c in eval_configs for v in dataset_views(Path(dataset) / c)],
                                  params.validation_views)
    if params.warm_start and not shipped:
        raise ValueError("train_materials.warm_start needs the shipped weights (input shipped)")
    train(train_views, val_views, out, params, net_params, loss_params, name=model,
          start_weights=shipped if params.warm_start else None)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    from hybridscene.core.files import read_yaml

    # The lists and sections come from a YAML file: --setup FILE with dataset, train_configs, eval_configs,
    # network, loss, model; the rest as any stage.
    def with_setup(weights, report, curves, setup, params):
        s = read_yaml(setup)
        main(weights, report, curves, s["dataset"], s["train_configs"], s["eval_configs"], s.get("network", {}),
             s.get("loss", {}), s.get("model", "materials"), params)

    with_setup.__doc__ = main.__doc__
    stage.run_cli(with_setup, Params, inputs=(), outputs=("weights", "report", "curves"), extra=("setup",))
