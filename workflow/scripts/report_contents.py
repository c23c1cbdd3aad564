"""What the scene's HTML report covers (report/contents.md) and the studies it shows (report/studies/: copies of
the benchmarks/*.py tables and plots that exist); issue 12, part 3. The rule's inputs are what exists of the scene
when Snakemake plans the run."""

import logging

from hybridscene.core import stage
from hybridscene.core.files import atomic_path
from hybridscene.core.params import NoParams as Params

log = logging.getLogger(__name__)


def main(contents: str, studies: str, scene_dir: str, params: Params, study_files: list | None = None,
         roots: list = (), summary: str = "") -> None:
    """``scene_dir`` (results/<scene>), the ``study_files`` and other results ``roots`` that exist -> ``contents``
    (Markdown: what the report covers) and the folder ``studies`` (the study files copied). ``summary``: the scene
    summary, an input so that the report covers its jobs. Without ``study_files`` (the command line): the studies
    in ``scene_dir``/report."""
    from pathlib import Path

    from hybridscene.eval.report_files import collect_studies, contents_markdown
    from hybridscene.eval.report_files import contents as report_contents
    from hybridscene.eval.report_files import study_files as find_studies

    if study_files is None:
        study_files = find_studies([Path(scene_dir) / "report"])
    copied = collect_studies(list(study_files), studies)
    c = report_contents(scene_dir, copied, list(roots))
    with atomic_path(contents) as tmp:
        tmp.write_text(contents_markdown(c))
    log.info("report of %s: %d of %d stage reports, %d study files, %d other results; studies not run: %s",
             c["scene"], sum(s["found"] for s in c["stages"]), len(c["stages"]), len(copied), len(c["results"]),
             ", ".join(m["study"] for m in c["studies"]["missing"]) or "none")


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("scene_dir",), outputs=("contents", "studies"))
