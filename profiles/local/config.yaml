# The local default: `snakemake --workflow-profile profiles/local <target>` (README "Quick start").
# Every rule declares threads and resources (mem_mb, runtime, gpu: README "On a cluster or a GPU").
cores: 2                  # this machine's cores; --cores N on the command line wins
resources:
  gpu: 1                  # one job at a time of the rules that use a GPU when one is visible (torch, Mitsuba)
rerun-incomplete: true    # after a crash (kill -9, power loss) the same command reruns the unfinished jobs
latency-wait: 5
# The greedy scheduler: the default ILP one spends twice the CPU of Snakemake's own process choosing among
# interchangeable per-view jobs (400 jobs of 0.1 s on 2 cores, one GPU slot: 35.5 against 16.4 CPU s, 72 against
# 54 s wall), and on 2 cores that CPU is taken from the jobs.
scheduler: greedy
