# SLURM through snakemake-executor-plugin-slurm (pip install snakemake-executor-plugin-slurm):
#   snakemake --workflow-profile profiles/slurm <target>
# The rules' resources are the plugin's own names, so each job asks SLURM for what its rule declares:
#   threads -> --cpus-per-task, mem_mb -> --mem (MB), runtime -> --time (minutes), gpu -> --gpus.
# A rule with gpu=1 (torch's depth stages, every Mitsuba stage) asks for one GPU and runs on the CPU when the
# node it gets has none (CUDA not usable); on a cluster without GPU nodes, --set-resources RULE:gpu=0 per rule.
# Pick the partition and account with --default-resources slurm_partition=NAME slurm_account=NAME (or add them
# under default-resources below); software: --software-deployment-method conda (envs/*.yaml).
executor: slurm
jobs: 100                 # jobs queued or running at once
latency-wait: 60          # shared file systems show a job's outputs late
rerun-incomplete: true    # a job killed by SLURM (time limit, preemption, node failure) is rerun by the same command
retries: 1                # one more try of a failed job (node failures), with the same resources
default-resources:        # rules that declare nothing (the aggregate targets)
  mem_mb: 1000
  runtime: 10
