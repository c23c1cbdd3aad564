"""What the HTML report of a scene shows (issue 12, part 3):

    snakemake --cores 2 results/<scene>/report/contents.md
    snakemake --report results/<scene>/report.html results/<scene>/report/contents.md

Snakemake's report shows the outputs flagged with ``report(...)`` in the rules (a category per stage family:
:data:`CATEGORIES`) of the jobs behind its targets, and each of those files must exist. So the report's target is
``report/contents.md`` of the ``report_contents`` rule, whose inputs are what exists of the scene: its summary
(``report/summary.md``, itself over the stage reports that exist), the results that are no stage report's inputs
(:func:`report_roots`) and the studies. The studies are the accuracy-against-time tables and plots of
``benchmarks/*.py``, scripts run by people, not jobs (``results/<scene>/report/benchmark_<study>.{md,png}``,
``benchmark_dataset.*`` in the dataset's folder; :data:`STUDIES`), and the training curves of the shipped material
weights (``resources/models/materials_<model>_curves.png``): the rule copies them into ``report/studies/``, where
the report finds them under their stage family (:func:`study_category`). ``contents.md`` lists what was found and
what was not run, with the command that runs each missing study.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from ..core.errors import PipelineError

# Report category per stage family (the rules' report(..., category=REPORT_CATEGORY[family])).
CATEGORIES = {
    "summary": "Summary",
    "capture": "Capture",
    "sfm": "SfM",
    "mvs": "MVS and meshing",
    "texture": "Texture",
    "harmonization": "Harmonization",
    "ibr": "IBR",
    "dataset": "Dataset",
    "materials": "Materials",
    "rerender": "Re-rendering",
}
# The studies of benchmarks/*.py: file stem -> (stage family, the command that writes it; {scene} is the scene).
STUDIES = {
    "benchmark_capture": ("capture", "python benchmarks/capture_sfm.py --scene {scene} --part capture"),
    "benchmark_sfm": ("sfm", "python benchmarks/capture_sfm.py --scene {scene} --part sfm"),
    "benchmark_mvs": ("mvs", "python benchmarks/mvs_mesh.py --scene {scene} --part depth"),
    "benchmark_mvs_stages": ("mvs", "python benchmarks/mvs_mesh.py --scene {scene} --part depth"),
    "benchmark_mesh": ("mvs", "python benchmarks/mvs_mesh.py --scene {scene} --part mesh"),
    "benchmark_free_space": ("mvs", "python benchmarks/mvs_free_space.py --scene {scene}"),
    "benchmark_harmonize": ("harmonization", "python benchmarks/harmonize.py --scene {scene}"),
    "benchmark_harmonize_scaling": ("harmonization", "python benchmarks/harmonize_scaling.py --scene {scene}"),
    "benchmark_harmonize_scaling_jobs": ("harmonization", "python benchmarks/harmonize_scaling.py --scene {scene}"),
    "benchmark_material_stats": ("materials", "python benchmarks/material_stats.py --scene {scene}"),
    "benchmark_dataset": ("dataset", "python benchmarks/dataset_render.py"),  # in results/dataset/report/
}
CURVES_PREFIX = "materials_"  # resources/models/materials_<model>_curves.png: a materials study
STUDY_GLOB = "benchmark_*"
TABLE_SUFFIX, PLOT_SUFFIX = ".md", ".png"


def study_files(report_dirs: list[str | Path], curves: list[str | Path] = ()) -> list[Path]:
    """The studies that exist: ``benchmark_*.md`` and ``benchmark_*.png`` in each of ``report_dirs`` (a folder that
    does not exist gives none), and those of the files ``curves`` that exist; sorted by name, each name once (the
    first folder's)."""
    found: dict[str, Path] = {}
    for folder in map(Path, report_dirs):
        if folder.is_dir():
            for p in sorted(folder.glob(STUDY_GLOB)):
                if p.is_file() and p.suffix in (TABLE_SUFFIX, PLOT_SUFFIX):
                    found.setdefault(p.name, p)
    for p in map(Path, curves):
        if p.is_file():
            found.setdefault(p.name, p)
    return [found[k] for k in sorted(found)]


def study_category(stem: str) -> str:
    """The report category of a study file (its name without suffix): its family's (:data:`STUDIES`), Materials for
    the training curves, "Other studies" for a stem this module does not know."""
    if stem in STUDIES:
        return CATEGORIES[STUDIES[stem][0]]
    if stem.startswith(CURVES_PREFIX):
        return CATEGORIES["materials"]
    return "Other studies"


def report_roots(scene: str, dataset: str, weights: str, models: list[str]) -> list[str]:
    """Candidate results of ``results/<scene>`` whose jobs the report covers besides the summary's stage reports:
    the atlas (merge_materials' previews), the training dataset's report and material evaluation, the trained
    networks when ``weights`` (predict_materials.weights) is "trained". The rule keeps those that exist."""
    roots = [f"results/{scene}/atlas.exr", f"results/{dataset}/report/dataset.json",
             f"results/{dataset}/report/materials.json"]
    if weights == "trained":
        roots += [f"results/models/materials/{m}/weights.pt" for m in models]
    return roots


def shipped_curves(weights: str, models: list[str], repo: str | Path = ".") -> list[str]:
    """The training curves of the shipped weights (``resources/models/materials_<model>_curves.png``) when
    ``weights`` is "shipped", else none."""
    if weights != "shipped":
        return []
    return [str(Path(repo) / f"resources/models/materials_{m}_curves.png") for m in models]


def collect_studies(files: list[str | Path], folder: str | Path) -> list[str]:
    """Copy the Markdown and PNG ``files`` into ``folder`` (created). Two files of one name, or another suffix, are
    a :class:`PipelineError`. -> the names copied."""
    seen: dict[str, Path] = {}
    Path(folder).mkdir(parents=True, exist_ok=True)
    for f in map(Path, files):
        if f.name in seen:
            raise PipelineError(f"two studies named {f.name} (the other: {seen[f.name]})", f)
        if f.suffix not in (TABLE_SUFFIX, PLOT_SUFFIX):
            raise PipelineError(f"a study is a {TABLE_SUFFIX} table or a {PLOT_SUFFIX} plot, not "
                                f"{f.suffix or 'a file without suffix'}", f)
        seen[f.name] = f
        shutil.copyfile(f, Path(folder) / f.name)
    return sorted(seen)


def contents(scene_dir: str | Path, studies: list[str], roots: list[str]) -> dict:
    """What the report of ``scene_dir`` (results/<scene>) covers: {"scene", "stages": [{"stage", "report",
    "found"}] (:data:`hybridscene.eval.summary.STAGES`), "studies": {"found": names, "missing": [{"study",
    "command"}]}, "results": roots (found)}. ``studies``: the study files copied; ``roots``: the results found."""
    from .summary import STAGES

    scene_dir = Path(scene_dir)
    stems = {Path(s).stem for s in studies}
    stages = [{"stage": name, "report": f"report/{report}", "found": (scene_dir / "report" / report).is_file()}
              for name, _, report, _ in STAGES if report]
    missing = [{"study": stem, "command": command.format(scene=scene_dir.name)}
               for stem, (_, command) in STUDIES.items() if stem not in stems]
    return {"scene": scene_dir.name, "stages": stages,
            "studies": {"found": sorted(Path(s).name for s in studies), "missing": missing},
            "results": sorted(roots)}


def contents_markdown(c: dict) -> str:
    """:func:`contents` as Markdown."""
    lines = [f"# Report of {c['scene']}: what it covers", "", "| stage family | report | found |",
             "| --- | --- | --- |"]
    lines += [f"| {s['stage']} | {s['report']} | {'yes' if s['found'] else 'not run'} |" for s in c["stages"]]
    lines += ["", "Studies (benchmarks/*.py, run by hand; their tables and plots are under their stage family):", ""]
    lines += [f"- {name}" for name in c["studies"]["found"]] or ["- none found"]
    if c["studies"]["missing"]:
        lines += ["", "Studies not run (the command writes them; then rebuild the report):", ""]
        lines += [f"- {m['study']}: `{m['command']}`" for m in c["studies"]["missing"]]
    lines += ["", "Other results whose jobs the report covers:", ""]
    lines += [f"- {r}" for r in c["results"]] or ["- none"]
    return "\n".join(lines) + "\n"
