"""Export the weights, report and curves of a material-network checkpoint (a run in progress, stopped or done):
what is shipped in resources/models/ (README, "Material networks"). Not a Snakemake stage: people run it.

    python -m hybridscene.materials.export --checkpoint results/models/materials/ours/checkpoint.pt \\
        --model ours --dataset results/dataset --out resources/models/materials_ours
writes ``<out>.pt`` (float16 weights + summary), ``<out>.json`` (the report) and ``<out>_curves.png``. With
``--tiny results/dataset_tiny`` the report also holds ``tiny_validation``: the MSE per map of the exported
(float16) weights, in float32, on the views of that dataset's ``eval_000``, a fixed set the tests rebuild and
check the shipped weights against.
"""

import argparse
import json
import logging
from pathlib import Path

from ..core import stage
from .training import ViewCache, dataset_views, export_checkpoint, load_weights, plot_curves, validate

TINY_CONFIGURATION = "eval_000"

log = logging.getLogger(__name__)


def describe_dataset(dataset: Path) -> dict:
    """Training-data description (for checkpoints that do not carry it): configurations and view counts."""
    train = sorted(p.name for p in dataset.glob("train_*") if (p / "stats").is_dir())
    evals = sorted(p.name for p in dataset.glob("eval_*") if (p / "stats").is_dir())
    return {"training_configurations": train,
            "training_views": sum(len(dataset_views(dataset / c)) for c in train),
            "evaluation_configurations": evals}


def tiny_validation(weights: Path, tiny: Path) -> dict:
    """MSE per map of ``weights`` on the views of ``tiny/eval_000`` (float32, the solver as at inference)."""
    import torch

    nets, net_params, _ = load_weights(weights, torch.device("cpu"))
    views = dataset_views(tiny / TINY_CONFIGURATION)
    mse = validate(nets, ViewCache(views, 1000), net_params, torch.device("cpu"), None, "float32")
    return {"configuration": f"{tiny.name}/{TINY_CONFIGURATION}", "views": len(views), "precision": "float32",
            "mse": mse}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--model", required=True, help="the model's name (ours, no_rp)")
    ap.add_argument("--out", required=True, help="output prefix: <out>.pt, <out>.json, <out>_curves.png")
    ap.add_argument("--dataset", help="dataset folder, to describe the data of checkpoints that do not")
    ap.add_argument("--tiny", help="the dataset_tiny folder (with statistics): adds tiny_validation to the report")
    args = ap.parse_args(argv)
    stage.setup_logging(None)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = describe_dataset(Path(args.dataset)) if args.dataset else None
    rep = export_checkpoint(args.checkpoint, out.with_suffix(".pt"), out.with_suffix(".json"), args.model, data)
    if args.tiny:
        rep["tiny_validation"] = tiny_validation(out.with_suffix(".pt"), Path(args.tiny))
        out.with_suffix(".json").write_text(json.dumps(rep, indent=1))
    plot_curves(rep["history"], out.parent / f"{out.name}_curves.png",
                f"{args.model}: step {rep['step']} of {rep['total_steps']}")
    log.info("%s: step %d of %d (%.0f s of training), validation %s -> %s.pt", args.model, rep["step"],
             rep["total_steps"], rep["training_seconds"], rep["validation"], out)


if __name__ == "__main__":
    main()
