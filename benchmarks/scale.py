"""Memory and time per stage against the number of views: the toy scene at 24, 96 and 200 views of a cheap
configuration (320x240, 2 spp; at 160x120 SfM registered 7 of 21 train views of the 24-view ring), each run by
Snakemake in its own folder, then per rule the peak RSS (the
largest ``max_rss`` of its jobs' benchmark files), the jobs and their summed wall seconds; last, the CPU seconds of
Snakemake's own process (scheduling, job submission, file checks) against the run's wall seconds.

    .venv/bin/python benchmarks/scale.py --work /tmp/scale [--views 24 96 200] [--target report/texture.json ...] \
        [--forceall] [--scheduler ilp]
    .venv/bin/python benchmarks/scale.py --table RUN_DIR/results/SCENE   # the table of a finished run only

Writes ``<work>/scale.md`` (and prints it). Long: 200 views are 200 renders and 3 x 175 depth jobs."""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml
from hybridscene.core.stage import logged_peak_rss_mb

REPO = Path(__file__).resolve().parents[1]


def stage_table(scene_dir: Path) -> dict[str, dict]:
    """rule -> {"jobs", "wall_s", "max_rss_mb"} from ``scene_dir/benchmarks`` (per-view rules: one folder). The
    peak RSS of a job is the stage's own figure (the last line of its log under ``scene_dir/logs``, the same path:
    exact) where the log has it, else the benchmark's ``max_rss`` (sampled every 0.5 s, after 30 s every 30 s)."""
    rows: dict[str, dict] = {}
    for tsv in sorted((scene_dir / "benchmarks").rglob("*.tsv")):
        rel = tsv.relative_to(scene_dir / "benchmarks")
        rule = rel.parts[0] if len(rel.parts) > 1 else tsv.stem
        with open(tsv) as f:
            rec = next(csv.DictReader(f, delimiter="\t"))
        r = rows.setdefault(rule, {"jobs": 0, "wall_s": 0.0, "max_rss_mb": 0.0})
        r["jobs"] += 1
        r["wall_s"] += float(rec["s"])
        rss = rec.get("max_rss", "NA")
        sampled = float(rss) if rss not in ("NA", "-", "") else 0.0
        log = scene_dir / "logs" / rel.with_suffix(".log")
        exact = logged_peak_rss_mb(log.read_text(errors="replace")) if log.is_file() else None
        r["max_rss_mb"] = max(r["max_rss_mb"], exact if exact is not None else sampled)
    return rows


def run_measuring_own_cpu(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd`` to completion (error if it fails); return (its own CPU seconds, user + system of that process
    alone, not of the jobs it starts; wall seconds). Read from /proc/PID/stat every second until it exits: the
    last second's CPU is not counted."""
    tick = os.sysconf("SC_CLK_TCK")
    start = time.monotonic()
    proc = subprocess.Popen(cmd)
    cpu = 0.0
    while proc.poll() is None:
        try:
            fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            cpu = (int(fields[11]) + int(fields[12])) / tick  # utime, stime (fields 14, 15 of stat(5))
        except (OSError, IndexError, ValueError):
            pass
        time.sleep(1.0)
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return cpu, time.monotonic() - start


def markdown(tables: dict[int, dict[str, dict]], own: dict[int, tuple[float, float]] | None = None) -> str:
    """The per-rule table; ``own``: view count -> (Snakemake's own CPU s, the run's wall s), a last row."""
    counts = sorted(tables)
    rules = sorted({r for t in tables.values() for r in t})
    head = "| rule | " + " | ".join(f"{n} views: jobs, wall s, peak RSS MB" for n in counts) + " |"
    lines = [head, "| --- |" + " --- |" * len(counts)]
    for rule in rules:
        cells = []
        for n in counts:
            r = tables[n].get(rule)
            cells.append(f"{r['jobs']}, {r['wall_s']:.0f}, {r['max_rss_mb']:.0f}" if r else "-")
        lines.append(f"| {rule} | " + " | ".join(cells) + " |")
    if own:
        cells = [f"CPU {own[n][0]:.0f} s in {own[n][1]:.0f} s wall" if n in own else "-" for n in counts]
        lines.append("| (Snakemake's own process) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path)
    ap.add_argument("--views", type=int, nargs="+", default=[24, 96, 200])
    ap.add_argument("--target", nargs="+", default=["report/texture.json"],
                    help="files under results/<scene>/ to make (e.g. atlas.exr report/ibr.json for the whole DAG)")
    ap.add_argument("--cores", default="2")
    ap.add_argument("--size", type=int, nargs=2, default=[320, 240], metavar=("WIDTH", "HEIGHT"))
    ap.add_argument("--forceall", action="store_true",
                    help="rerun every job (a table of one code version: after changing a stage or the "
                         "measurement, old logs would mix in)")
    ap.add_argument("--rerun-triggers", nargs="+", metavar="TRIGGER",
                    help="Snakemake's rerun triggers (e.g. mtime input: extend a finished run to more targets "
                         "without rerunning the jobs whose code or parameters changed since)")
    ap.add_argument("--scheduler", choices=("greedy", "ilp"),
                    help="Snakemake's job scheduler (default: the local profile's, greedy)")
    ap.add_argument("--table", type=Path, help="only print the table of this finished scene folder")
    args = ap.parse_args()
    if args.table:
        views = yaml.safe_load((args.table / "capture/views.json").read_text())
        print(markdown({len(views["train"]) + len(views["heldout"]): stage_table(args.table)}))
        return
    if args.work is None:
        ap.error("--work is required")
    tables, own = {}, {}
    for n in args.views:
        scene = f"toy_scale_{n}"
        work = args.work.resolve() / scene
        work.mkdir(parents=True, exist_ok=True)
        cfg = work / "scale.yaml"
        cfg.write_text(yaml.safe_dump({"scenes": {scene: {
            "kind": "toy", "description": str(REPO / "resources/scenes/toy/scene.yaml"),
            "overrides": {"camera_rig": {"n_views": n, "width": args.size[0], "height": args.size[1]},
                          "render": {"spp": 2}}}}}))
        # The target first: --configfile takes every value after it.
        cmd = [sys.executable, "-m", "snakemake", *(f"results/{scene}/{t}" for t in args.target), "-s",
               str(REPO / "Snakefile"),
               "--directory", str(work), "--workflow-profile", str(REPO / "profiles/local"), "--cores", args.cores]
        cmd += ["--scheduler", args.scheduler] if args.scheduler else []
        cmd += ["--forceall"] if args.forceall else []
        cmd += ["--rerun-triggers", *args.rerun_triggers] if args.rerun_triggers else []
        own[n] = run_measuring_own_cpu(cmd + ["--configfile", str(REPO / "config/config.yaml"), str(cfg)])
        tables[n] = stage_table(work / "results" / scene)
        text = markdown(tables, own)
        (args.work / "scale.md").write_text(text + "\n")  # after each run: a stopped sweep keeps what it measured
    print(text)


if __name__ == "__main__":
    main()
