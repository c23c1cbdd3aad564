"""The neural-rendering report of one variable scene: report/neural.json and neural.png from the measurement,
the budgeted training and the two training runs (active exploration, uniform ablation)."""

import logging

from hybridscene.core import stage
from hybridscene.core.params import NoParams as Params

log = logging.getLogger(__name__)


def main(measure: str, budget: str, active: str, uniform: str, report: str, plot: str, params: Params) -> None:
    """Merge the JSON inputs into ``report`` and draw ``plot``."""
    from hybridscene.eval.neural_report import write_report

    write_report(measure, budget, active, uniform, report, plot)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("measure", "budget", "active", "uniform"), outputs=("report", "plot"))
