"""A single-node Slurm cluster on this machine (Debian's slurm-wlm and munge, as root), for running the studies
through the real scheduler — what the tests and CI do, and a way to try `hydra/launcher=submitit_slurm`
before a real cluster:

    python benchmarks/slurm_node.py up [--dir /tmp/slurm]      # prints: export SLURM_CONF=...
    SLURM_CONF=/tmp/slurm/slurm.conf python -m safelang.study timing --seeds 1 \\
        hydra/launcher=submitit_slurm hydra.launcher.partition=debug
    python benchmarks/slurm_node.py down [--dir /tmp/slurm]

Everything it writes (config, state, logs, pid files) lives in ``--dir``; munged runs with the package's key.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

DAEMONS = ("slurmctld", "slurmd")


def missing() -> list[str]:
    """The programs a local cluster needs that are not installed (empty: ready)."""
    return [p for p in ("munged", "slurmctld", "slurmd", "sbatch", "sinfo") if shutil.which(p) is None]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def config(folder: Path, host: str, cpus: int, memory_mb: int) -> str:
    """slurm.conf for one node that is also the controller (no accounting, no cgroups)."""
    ctl, node = _free_port(), _free_port()
    return "\n".join([
        "ClusterName=safelang", f"SlurmctldHost={host}(127.0.0.1)", "SlurmUser=root", "SlurmdUser=root",
        "AuthType=auth/munge", f"SlurmctldPort={ctl}", f"SlurmdPort={node}",
        f"StateSaveLocation={folder}/state", f"SlurmdSpoolDir={folder}/spool",
        f"SlurmctldPidFile={folder}/slurmctld.pid", f"SlurmdPidFile={folder}/slurmd.pid",
        f"SlurmctldLogFile={folder}/slurmctld.log", f"SlurmdLogFile={folder}/slurmd.log",
        "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none", "SelectType=select/cons_tres",
        "SelectTypeParameters=CR_Core", "SchedulerType=sched/backfill", "ReturnToService=2", "MpiDefault=none",
        "JobAcctGatherType=jobacct_gather/none", "AccountingStorageType=accounting_storage/none",
        "JobCompType=jobcomp/none", "SwitchType=switch/none", "SlurmctldTimeout=30", "SlurmdTimeout=30",
        f"NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={memory_mb} State=UNKNOWN",
        f"PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP", ""])


def up(folder: Path, timeout: float = 60.0) -> dict[str, str]:
    """Start munged (if not running), slurmctld and slurmd with a config in ``folder``; wait until the node
    is idle. Returns the environment to use (``SLURM_CONF``). Raises ``RuntimeError`` with the logs' tail."""
    if os.geteuid() != 0:
        raise RuntimeError("a local Slurm node needs root (it runs slurmd and munged)")
    if missing():
        raise RuntimeError(f"not installed: {', '.join(missing())} (apt-get install slurm-wlm munge)")
    folder = Path(folder).absolute()
    for sub in ("state", "spool"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    host = socket.gethostname().split(".")[0]
    memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2**20
    conf = folder / "slurm.conf"
    conf.write_text(config(folder, host, os.cpu_count() or 1, int(memory * 0.9)))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    if subprocess.run(["pgrep", "-x", "munged"], capture_output=True).returncode != 0:
        Path("/run/munge").mkdir(parents=True, exist_ok=True)
        subprocess.run(["munged", "--force"], check=True)
    for daemon in DAEMONS:
        subprocess.run([daemon, "-f", str(conf)], env=env, check=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = subprocess.run(["sinfo", "-h", "-o", "%T"], env=env, capture_output=True, text=True).stdout.strip()
        if state in ("idle", "mixed", "allocated"):
            return {"SLURM_CONF": str(conf)}
        time.sleep(0.5)
    logs = "\n".join((folder / f"{d}.log").read_text()[-800:] for d in DAEMONS if (folder / f"{d}.log").exists())
    down(folder)
    raise RuntimeError(f"the Slurm node did not come up within {timeout:.0f} s (state {state!r}):\n{logs}")


def down(folder: Path) -> None:
    """Stop the daemons ``up`` started (munged stays: other users of munge may need it)."""
    for daemon in DAEMONS:
        pid_file = Path(folder) / f"{daemon}.pid"
        try:
            os.kill(int(pid_file.read_text().strip()), signal.SIGTERM)
        except (FileNotFoundError, ValueError, ProcessLookupError):
            pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("up", "down"))
    ap.add_argument("--dir", type=Path, default=Path("/tmp/safelang-slurm"))
    args = ap.parse_args()
    if args.action == "up":
        env = up(args.dir)
        print(f"export SLURM_CONF={env['SLURM_CONF']}")
    else:
        down(args.dir)


if __name__ == "__main__":
    main()
