"""One line per stage family of a scene: time, memory, the main accuracy figure against its goal (issue 12, part 3).

Times and memory come from the Snakemake benchmarks (``results/<scene>/benchmarks/<rule>.tsv`` and
``benchmarks/<rule>/**/*.tsv``: the ``s`` column summed over the jobs, the largest ``max_rss`` in MB); the figures
from the stage reports under ``results/<scene>/report/``, with the goals of the issues (1 to 12). A report that is
not there gives "not run"; a key it lacks gives "report lacks <key>", never an error.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path

# Stage families: (name, rules whose benchmarks count (a trailing * matches a prefix), report, figure function).
Figure = tuple[str, bool | None]


def _get(d: dict, *keys):
    for k in keys:
        d = d[k]
    return d


def _sfm(r: dict) -> Figure:
    rot, pos = r["rotation_error_deg"]["max"], r["position_error_fraction"]["max"]
    met = r["registered"] == r["total"] and rot < 0.1 and pos < 0.005
    return (f"{r['registered']}/{r['total']} views, rotation error max {rot:.3f} deg, position error max "
            f"{100 * pos:.3f}% of the extent (goal: all, < 0.1 deg, < 0.5%)", met)


def _mvs(r: dict) -> Figure:
    f = r["mesh"]["fscore"]
    return f"mesh F-score {f:.3f} at 1% of the extent (goal >= 0.8)", f >= 0.8


def _texture(r: dict) -> Figure:
    m = r["mean"]
    return f"held-out PSNR {m['psnr']:.2f} dB, after gain {m['psnr_gain']:.2f} dB (no goal: the Texture baseline)", None


def _goals(r: dict, where: tuple = ("goals",)) -> Figure:
    g = _get(r, *where)
    flags = {k: v for k, v in g.items() if isinstance(v, bool)}
    if not flags:
        flags = {f"{k}.{kk}": vv for k, v in g.items() if isinstance(v, dict) for kk, vv in v.items()
                 if isinstance(vv, bool)}
    text = ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in flags.items()) or "no goal flags"
    return f"goals: {text}", (all(flags.values()) if flags else None)


def _ibr(r: dict) -> Figure:
    parts, met = [], []
    for inp, v in r["inputs"].items():
        text, ok = _goals(v)
        parts.append(f"{inp}: {text[len('goals: '):]}")
        met.append(ok)
    return "; ".join(parts), (all(m for m in met if m is not None) if met else None)


def _rerender(r: dict) -> Figure:
    w = r["worst"]
    return (f"worst edit: chosen settings {w['speedup']:.1f}x faster than the full setting at "
            f"{w['psnr_loss_db']:.2f} dB PSNR loss (goal >= 3x at <= 1 dB, every edit)", r["goal"]["met_all"])


STAGES: list[tuple[str, tuple[str, ...], str | None, Callable[[dict], Figure] | None]] = [
    ("capture", ("build_toy_scene", "render_toy_view*", "prepare_mitsuba_scene", "render_mitsuba_view",
                 "plan_photos", "import_photo", "decode_image"), None, None),
    ("sfm", ("run_sfm", "evaluate_sfm", "metric_cameras"), "sfm.json", _sfm),
    ("mvs", ("decode_undistorted", "select_views", "estimate_depth", "refine_depth", "filter_depth", "fuse_depth",
             "mesh_points", "evaluate_mvs"), "mvs.json", _mvs),
    ("texture", ("texture_mesh", "evaluate_texture"), "texture.json", _texture),
    ("harmonization", ("variance_mesh", "normalize_view", "rebake_normalized", "harmonize_view", "harmonize_baseline",
                       "vd_texture", "rebake_texture", "evaluate_texture_harmonized", "evaluate_harmonization"),
     "harmonize.json", _goals),
    ("ibr", ("pvm_mesh", "pvm_tiles", "render_novel_view", "render_camera_path", "evaluate_ibr"), "ibr.json", _ibr),
    ("materials", ("render_mesh_depth", "material_stats", "predict_materials", "merge_materials",
                   "evaluate_materials_scene", "report_materials"), "materials.json", _goals),
    ("rerender", ("rerender", "rerender_video", "export_edited_scene", "compare_rerender", "report_rerender"),
     "rerender.json", _rerender),
]


def _benchmark_files(folder: Path, rule: str) -> list[Path]:
    if rule.endswith("*"):
        entries = [p for p in folder.glob(rule) if p.is_dir() or p.suffix == ".tsv"]
    else:
        entries = [p for p in (folder / f"{rule}.tsv", folder / rule) if p.exists()]
    files = []
    for e in entries:
        files += sorted(e.rglob("*.tsv")) if e.is_dir() else [e]
    return files


def benchmark_totals(folder: str | Path, rules: tuple[str, ...]) -> dict:
    """{"jobs", "seconds" (sum of ``s``), "max_rss_mb" (largest ``max_rss``), "by_rule": {rule: seconds}} over the
    benchmark TSVs of ``rules`` under ``folder``; rows with a non-numeric value are skipped."""
    folder = Path(folder)
    out = {"jobs": 0, "seconds": 0.0, "max_rss_mb": 0.0, "by_rule": {}}
    for rule in rules:
        for f in _benchmark_files(folder, rule):
            with open(f, newline="") as fh:
                for row in csv.DictReader(fh, delimiter="\t"):
                    try:
                        s, rss = float(row["s"]), float(row.get("max_rss") or 0)
                    except (KeyError, ValueError):
                        continue
                    out["jobs"] += 1
                    out["seconds"] += s
                    out["max_rss_mb"] = max(out["max_rss_mb"], rss)
                    key = rule.rstrip("*")
                    out["by_rule"][key] = out["by_rule"].get(key, 0.0) + s
    return out


def summarize_scene(scene_dir: str | Path) -> dict:
    """{"scene", "stages": [{"stage", "jobs", "seconds", "max_rss_mb", "by_rule", "report", "figure", "goal_met"}]}
    of ``results/<scene>`` (``scene_dir``); ``goal_met`` is True, False or None (no goal, or not run)."""
    scene_dir = Path(scene_dir)
    stages = []
    for name, rules, report, fn in STAGES:
        row = {"stage": name, **benchmark_totals(scene_dir / "benchmarks", rules),
               "report": None, "figure": "no accuracy figure", "goal_met": None}
        if report is not None:
            path = scene_dir / "report" / report
            row["report"] = str(path)
            if not path.is_file():
                row["figure"] = "not run"
            else:
                try:
                    row["figure"], row["goal_met"] = fn(json.loads(path.read_text()))
                except (KeyError, TypeError, IndexError) as e:
                    row["figure"] = f"report lacks {e}"
                except json.JSONDecodeError as e:
                    row["figure"] = f"unreadable report ({e.msg})"
        stages.append(row)
    return {"scene": scene_dir.name, "stages": stages}


def _duration(s: float) -> str:
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min" if s < 7200 else f"{s / 3600:.1f} h"


def markdown(summary: dict) -> str:
    """The summary as a Markdown table (one line per stage)."""
    lines = [f"# {summary['scene']}: time, memory and accuracy per stage", "",
             "| stage | jobs | time (sum of jobs) | peak memory | main accuracy figure | goal |",
             "| --- | ---: | ---: | ---: | --- | --- |"]
    for r in summary["stages"]:
        goal = {True: "met", False: "NOT met", None: "-"}[r["goal_met"]]
        mem = f"{r['max_rss_mb']:.0f} MB" if r["jobs"] else "-"
        lines.append(f"| {r['stage']} | {r['jobs']} | {_duration(r['seconds']) if r['jobs'] else '-'} | {mem} | "
                     f"{r['figure']} | {goal} |")
    lines += ["", "Times: Snakemake benchmarks (benchmarks/), summed over the stage's jobs (wall seconds of each job); "
              "memory: the largest max_rss of one job.", ""]
    return "\n".join(lines)
