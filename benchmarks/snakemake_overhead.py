"""Snakemake's own CPU against its job-rate-limit timespan, on a synthetic DAG shaped like the per-view stages:
``--views`` quick jobs, then as many jobs of ``--job-seconds`` (sleep) that each read every view's file (as
``material_stats`` reads every view), on ``--cores`` cores. Each setting runs ``--repeats`` times, alternating;
prints Snakemake's own CPU seconds (its process alone: scale.run_measuring_own_cpu) and the wall seconds.

    .venv/bin/python benchmarks/snakemake_overhead.py [--views 100] [--timespans 100/1s 500/5s] [--repeats 3]

Measured here (100 views, 1 s jobs, 2 cores, 3 runs each, 2026-12-18, beside other jobs): 29-31 CPU s with
Snakemake's default 100/1s, 9.5-12 s with 500/5s, 57-59 s against 61-62 s wall (profiles/local uses 500/5s)."""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale import run_measuring_own_cpu  # noqa: E402

SNAKEFILE = '''
VIEWS = [f"v{i:03d}" for i in range(int(config["views"]))]

rule all:
    input: expand("stats/{v}.txt", v=VIEWS)

rule make_view:
    output: "views/{v}.txt"
    shell: "echo {wildcards.v} > {output}"

rule stats:
    input: expand("views/{v}.txt", v=VIEWS)
    output: "stats/{v}.txt"
    params: stage=lambda w: dict(config)
    threads: 1
    shell: "sleep %s; echo done > {output}"
'''


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=100)
    ap.add_argument("--job-seconds", type=float, default=1.0)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--timespans", nargs="+", default=["100/1s", "500/5s"])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "Snakefile").write_text(SNAKEFILE % args.job_seconds)
        for _ in range(args.repeats):
            for span in args.timespans:
                for d in ("views", "stats", ".snakemake"):
                    shutil.rmtree(work / d, ignore_errors=True)
                cpu, wall = run_measuring_own_cpu([
                    sys.executable, "-m", "snakemake", "-s", str(work / "Snakefile"), "-d", str(work), "--cores",
                    str(args.cores), "--scheduler", "greedy", "--quiet", "--max-jobs-per-timespan", span,
                    "--config", f"views={args.views}", "--", "all"])
                print(f"max-jobs-per-timespan {span}: Snakemake's own CPU {cpu:.1f} s, {wall:.1f} s wall", flush=True)


if __name__ == "__main__":
    main()
