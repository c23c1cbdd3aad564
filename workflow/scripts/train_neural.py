"""Train the neural renderer of one variable scene (issue 14): active exploration or the uniform ablation.

Resumable: ``checkpoint.pt`` beside the outputs lets a killed run continue where it stopped (rerun the same
command); ``progress.json`` there is rewritten at every progress line. Outputs: ``weights.pt`` (the network and
its settings), ``report.json`` (counts, worker events, loss curves, the explored states) and ``curves.png``.
"""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.files import write_json
from hybridscene.core.params import from_mapping
from hybridscene.neural.exploration import ExplorationParams
from hybridscene.neural.generator import GeneratorParams
from hybridscene.neural.settings import NeuralParams as Params

log = logging.getLogger(__name__)


def main(scene: str, weights: str, report: str, curves: str, mode: str, generator: dict, exploration: dict,
         params: Params, threads: int = 1) -> None:
    """Train on the variable scene ``scene`` (YAML) in ``mode`` (active, uniform); ``generator`` and
    ``exploration``: the config sections neural_generator and neural_exploration."""
    from hybridscene.eval.neural_report import plot_training
    from hybridscene.neural.training import GeneratorTrainer
    from hybridscene.neural.variable_scene import load_variable_scene

    out = Path(weights).parent
    if Path(report).parent != out or Path(curves).parent != out:
        raise ValueError("weights, report and curves must be in one folder (the checkpoint's)")
    vs = load_variable_scene(scene)
    gen = from_mapping(GeneratorParams, generator, "neural_generator")
    expl = from_mapping(ExplorationParams, exploration, "neural_exploration")
    trainer = GeneratorTrainer(vs, params, gen, expl, out, mode, threads=threads)
    progress = trainer.run()
    trainer.save_weights(weights)
    write_json(report, {**progress, "scene": vs.name, "parameters": [p.name for p in vs.parameters],
                        "history": trainer.history, "explored": trainer.explored,
                        "chains": {"accepted": trainer.chains.accepted.tolist(),
                                   "proposed": trainer.chains.proposed.tolist()},
                        "generator": vars(gen), "exploration": vars(trainer.expl)})
    plot_training({mode: trainer.history}, curves, f"{vs.name}: neural renderer ({mode})")


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    import argparse

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--mode", default="active", choices=("active", "uniform"))
    known, rest = pre.parse_known_args()

    def cli(scene, weights, report, curves, params, threads=1):
        main(scene, weights, report, curves, known.mode, {}, {}, params, threads)

    cli.__doc__ = main.__doc__
    stage.run_cli(cli, Params, inputs=("scene",), outputs=("weights", "report", "curves"))
