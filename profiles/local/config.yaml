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
# The job rate limit's timespan: while every core is busy and jobs are ready, Snakemake re-plans at the end of each
# timespan (its default, 100/1s: every second), going over every ready job and its inputs each time; on the 96-view
# scale run that was 43% of a core. 100 ready jobs of 1 s (each with 100 inputs, 2 cores, 3 runs each): 29-31 CPU s
# of Snakemake's own with 100/1s, 9.5-12 s with 500/5s, at 61-62 s against 57-59 s wall. A finished job still wakes
# the scheduler at once.
max-jobs-per-timespan: "500/5s"
