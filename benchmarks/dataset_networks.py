"""What the benchmarks of the material networks on dataset configurations share: their command-line options
(``--dataset``, ``--configs``, ``--weights``, ``--threads``) and the set-up those give (threads, the dataset's
report folder, the device, the networks)."""

from __future__ import annotations

import argparse
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The shared options: the dataset (``results/<dataset>``), its configurations, the weights, torch threads."""
    ap.add_argument("--dataset", default="dataset")
    ap.add_argument("--configs", nargs="+", default=["eval_000", "eval_001"])
    ap.add_argument("--weights", default=str(REPO / "resources/models/materials_ours.pt"))
    ap.add_argument("--threads", type=int, default=2)


def open_dataset(args: argparse.Namespace):
    """(dataset folder, its report folder (created), torch device, networks, NetworkParams) for the parsed
    options of :func:`add_arguments`."""
    from hybridscene.core.threads import set_threads, torch_device
    from hybridscene.materials.training import load_weights

    set_threads(args.threads)
    root = REPO / "results" / args.dataset
    report = root / "report"
    report.mkdir(parents=True, exist_ok=True)
    device = torch_device()
    nets, net_params, _ = load_weights(args.weights, device)
    return root, report, device, nets, net_params
