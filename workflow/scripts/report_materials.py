"""The material evaluation's report over several scenes: pooled MSE, re-rendering, seconds, goals (issue 11)."""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.files import read_json, write_json
from hybridscene.core.params import NoParams as Params
from hybridscene.eval.material_metrics import markdown_report, plot_report, summarize

log = logging.getLogger(__name__)


def main(scenes: list[str] | str, report: str, table: str, plot: str, params: Params) -> None:
    """``scenes``: the JSON reports of ``evaluate_materials`` (a list, or comma-separated) -> ``report`` (JSON:
    ``overall``, ``by_scene``, ``rerender``, ``seconds``, ``reference``, ``goals``), ``table`` (Markdown) and
    ``plot`` (PNG)."""
    paths = [p for p in scenes.split(",") if p] if isinstance(scenes, str) else list(scenes)
    out = summarize([read_json(p) for p in paths])
    out["sources"] = [str(p) for p in paths]
    write_json(report, out)
    Path(table).write_text(markdown_report(out))
    plot_report(out, plot)
    log.info("%d scenes: %s", len(paths), ", ".join(out["scenes"]))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("scenes",), outputs=("report", "table", "plot"))
