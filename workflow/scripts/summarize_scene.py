"""One line per stage of a scene: time, memory, main accuracy figure against its goal (report/summary.{json,md};
issue 12, part 3). Reads the scene's Snakemake benchmarks and the stage reports (the rule's inputs: those that
exist when the workflow is planned)."""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.files import atomic_path, write_json
from hybridscene.core.params import NoParams as Params

log = logging.getLogger(__name__)


def main(json: str, md: str, scene_dir: str, params: Params, reports: list = ()) -> None:
    """``scene_dir`` (results/<scene>) -> ``json`` and ``md``; ``reports`` are listed as the figures' sources."""
    from hybridscene.eval.summary import markdown, summarize_scene

    summary = summarize_scene(Path(scene_dir))
    write_json(json, summary)
    with atomic_path(md) as tmp:
        tmp.write_text(markdown(summary))
    for r in summary["stages"]:
        log.info("%s: %d jobs, %.0f s, %.0f MB; %s", r["stage"], r["jobs"], r["seconds"], r["max_rss_mb"], r["figure"])


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("scene_dir",), outputs=("json", "md"))
