"""A real single-node SLURM cluster on localhost, for the tests of the SLURM profile (tests/test_slurm.py).

Debian's ``slurm-wlm`` and ``munge`` (``.ci/run`` installs them): :func:`start` writes a munge key and a
``slurm.conf`` with this machine's cores and memory (state, spool, logs, pid files, the munge socket: all
under one folder; non-default ports; ``SlurmUser=root``, ``ProctrackType=proctrack/linuxproc``,
``TaskPlugin=task/none``, ``SelectType=select/cons_tres``; one GRES ``gpu`` without a device, so that the
rules' ``gpu=1`` is scheduled as on a GPU cluster, one such job at a time), starts ``munged``, ``slurmctld`` and
``slurmd`` directly, and waits until ``sinfo`` shows the node idle and ``srun hostname`` runs. :meth:`stop` ends
the three daemons by their pid files. When the daemons cannot start, :class:`SlurmUnavailable` says why.

By hand (as root)::

    python tests/local_slurm.py start /tmp/slurm     # prints the SLURM_CONF and PATH to export
    python tests/local_slurm.py stop /tmp/slurm
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

TOOLS = ("munged", "slurmctld", "slurmd", "sinfo", "sbatch", "srun", "squeue", "scancel")
DAEMONS = ("slurmd", "slurmctld", "munged")  # stopped in this order


class SlurmUnavailable(RuntimeError):
    """The local cluster could not be started; the message says why."""


@dataclass
class LocalSlurm:
    root: Path

    @property
    def conf(self) -> Path:
        return self.root / "slurm.conf"

    @property
    def env(self) -> dict[str, str]:
        """The environment of a SLURM client (snakemake with the slurm executor): this cluster's config, and
        ``bin/`` first on PATH (its ``srun`` exports SLURM_CONF: the jobstep plugin removes SLURM_* variables
        before the srun inside a job, and a real cluster keeps its config at the default /etc/slurm)."""
        return {**os.environ, "SLURM_CONF": str(self.conf),
                "PATH": f"{self.root / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"}

    def run(self, *cmd: str, timeout: float = 30) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, check=False, env=self.env, capture_output=True, text=True, timeout=timeout)

    def pid_file(self, daemon: str) -> Path:
        return self.root / "run" / f"{daemon}.pid"

    def stop(self) -> list[str]:
        """SIGTERM each daemon started here (by its pid file), SIGKILL after 10 s; -> the daemons stopped."""
        stopped = []
        for daemon in DAEMONS:
            pid_file = self.pid_file(daemon)
            try:
                pid = int(pid_file.read_text().split()[0])
            except (OSError, ValueError, IndexError):
                continue
            if not _is(pid, daemon):
                continue  # gone, or the pid is someone else's now
            os.kill(pid, signal.SIGTERM)
            deadline = time.monotonic() + 10
            while _is(pid, daemon) and time.monotonic() < deadline:
                time.sleep(0.2)
            if _is(pid, daemon):
                os.kill(pid, signal.SIGKILL)
            stopped.append(daemon)
        return stopped

    def logs(self, lines: int = 15) -> str:
        out = []
        for log in sorted((self.root / "log").glob("*.log")):
            tail = log.read_text(errors="replace").splitlines()[-lines:]
            out.append(f"--- {log.name}\n" + "\n".join(tail))
        return "\n".join(out)


def _is(pid: int, daemon: str) -> bool:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip() == daemon
    except OSError:
        return False


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _memory_mb() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal:"):
            return int(line.split()[1]) // 1024
    raise SlurmUnavailable("no MemTotal in /proc/meminfo")


def slurm_conf(root: Path, node: str, cpus: int, memory_mb: int, ports: tuple[int, int]) -> str:
    """The cluster's slurm.conf: one node ``node`` with ``cpus`` CPUs and ``memory_mb`` MB, one partition."""
    return f"""\
ClusterName=hybridscene-test
SlurmctldHost={node}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort={ports[0]}
SlurmdPort={ports[1]}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={root}/munge/munge.socket
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/run/slurmctld.pid
SlurmdPidFile={root}/run/slurmd.pid
SlurmctldLogFile={root}/log/slurmctld.log
SlurmdLogFile={root}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
MinJobAge=600
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
GresTypes=gpu
NodeName={node} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={memory_mb} Gres=gpu:1 State=UNKNOWN
PartitionName=debug Nodes={node} Default=YES MaxTime=INFINITE State=UP
"""


def start(root: str | Path, timeout: float = 60) -> LocalSlurm:
    """Start munged, slurmctld and slurmd with their files under ``root`` (created); -> the cluster, idle
    and tested with ``srun hostname``. Raises :class:`SlurmUnavailable` (the daemons started are stopped)."""
    missing = [t for t in TOOLS if shutil.which(t) is None and not Path("/usr/sbin", t).exists()]
    if missing:
        raise SlurmUnavailable(f"{', '.join(missing)} not installed (apt-get install slurm-wlm munge)")
    if os.geteuid() != 0:
        raise SlurmUnavailable("the local cluster runs its daemons as root (SlurmUser=root); not root here")
    root = Path(root).resolve()
    for sub in ("munge", "state", "spool", "log", "run", "bin"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    root.chmod(0o755)
    (root / "munge").chmod(0o700)
    key = root / "munge" / "munge.key"
    if not key.exists():
        key.write_bytes(os.urandom(1024))
    key.chmod(0o600)
    node = socket.gethostname().split(".")[0]
    cpus = os.cpu_count() or 1
    memory = int(_memory_mb() * 0.8)
    cluster = LocalSlurm(root)
    cluster.conf.write_text(slurm_conf(root, node, cpus, memory, (_free_port(), _free_port())))
    # A GPU GRES without a device: jobs asking for one are scheduled one at a time and run on the CPU.
    (root / "gres.conf").write_text(f"NodeName={node} Name=gpu File=/dev/null\n")
    srun = root / "bin" / "srun"
    srun.write_text(f'#!/bin/sh\nSLURM_CONF={cluster.conf} exec {shutil.which("srun")} "$@"\n')
    srun.chmod(0o755)

    def daemon(*cmd: str) -> None:
        res = subprocess.run(cmd, check=False, env=cluster.env, capture_output=True, text=True, timeout=30)
        if res.returncode != 0:
            cluster.stop()
            raise SlurmUnavailable(f"{' '.join(cmd[:1])} exited {res.returncode}: {(res.stderr or res.stdout).strip()}"
                                   f"\n{cluster.logs()}")

    daemon("munged", "--force", f"--socket={root}/munge/munge.socket", f"--key-file={key}",
           f"--pid-file={cluster.pid_file('munged')}", f"--log-file={root}/log/munged.log",
           f"--seed-file={root}/munge/munged.seed")
    daemon("slurmctld", "-f", str(cluster.conf))
    daemon("slurmd", "-f", str(cluster.conf))
    deadline = time.monotonic() + timeout
    state = ""
    while time.monotonic() < deadline:
        res = cluster.run("sinfo", "-h", "-N", "-o", "%t")
        state = (res.stdout or res.stderr).strip()
        if res.returncode == 0 and state == "idle":
            break
        time.sleep(1)
    else:
        cluster.stop()
        raise SlurmUnavailable(f"the node did not become idle in {timeout:.0f} s (sinfo: {state!r})\n{cluster.logs()}")
    try:
        res = cluster.run("srun", "-N1", "-n1", "hostname", timeout=timeout)
    except subprocess.TimeoutExpired:
        res = None
    if res is None or res.returncode != 0 or res.stdout.strip() != node:
        cluster.stop()
        why = "timed out" if res is None else f"exit {res.returncode}: {res.stdout.strip()} {res.stderr.strip()}"
        raise SlurmUnavailable(f"srun hostname failed ({why})\n{cluster.logs()}")
    return cluster


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("start", "stop"):
        sys.exit("usage: python tests/local_slurm.py {start|stop} DIR")
    if sys.argv[1] == "start":
        try:
            c = start(sys.argv[2])
        except SlurmUnavailable as e:
            sys.exit(f"error: {e}")
        print(f"export SLURM_CONF={c.conf} PATH={c.root / 'bin'}:$PATH")
    else:
        print("stopped:", ", ".join(LocalSlurm(Path(sys.argv[2]).resolve()).stop()) or "nothing")
