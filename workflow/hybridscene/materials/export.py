"""Export the weights, report and curves of a material-network checkpoint (a run in progress, stopped or done):
what is shipped in resources/models/ (README, "Material networks"). Not a Snakemake stage: people run it.

    python -m hybridscene.materials.export --checkpoint results/models/materials/ours/checkpoint.pt \\
        --model ours --dataset results/dataset --out resources/models/materials_ours
writes ``<out>.pt`` (float16 weights + summary), ``<out>.json`` (the report) and ``<out>_curves.png``.
"""

import argparse
import logging
from pathlib import Path

from ..core import stage
from .training import dataset_views, export_checkpoint, plot_curves

log = logging.getLogger(__name__)


def describe_dataset(dataset: Path) -> dict:
    """Training-data description (for checkpoints that do not carry it): configurations and view counts."""
    train = sorted(p.name for p in dataset.glob("train_*") if (p / "stats").is_dir())
    evals = sorted(p.name for p in dataset.glob("eval_*") if (p / "stats").is_dir())
    return {"training_configurations": train,
            "training_views": sum(len(dataset_views(dataset / c)) for c in train),
            "evaluation_configurations": evals}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--model", required=True, help="the model's name (ours, no_rp)")
    ap.add_argument("--out", required=True, help="output prefix: <out>.pt, <out>.json, <out>_curves.png")
    ap.add_argument("--dataset", help="dataset folder, to describe the data of checkpoints that do not")
    args = ap.parse_args(argv)
    stage.setup_logging(None)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = describe_dataset(Path(args.dataset)) if args.dataset else None
    rep = export_checkpoint(args.checkpoint, out.with_suffix(".pt"), out.with_suffix(".json"), args.model, data)
    plot_curves(rep["history"], out.parent / f"{out.name}_curves.png",
                f"{args.model}: step {rep['step']} of {rep['total_steps']}")
    log.info("%s: step %d of %d (%.0f s of training), validation %s -> %s.pt", args.model, rep["step"],
             rep["total_steps"], rep["training_seconds"], rep["validation"], out)


if __name__ == "__main__":
    main()
