"""Start safelang's processes over ROS — the simulator behind ROS, the node, a spoken command, the teleop — each its
own process, as on a robot (for the tests, ``benchmarks/ros_rate.py`` and demos): over ROS 1 against a master of
their own on a free port; over ROS 2 in a DDS domain of their own (``ROS_DOMAIN_ID``, held with a lock file so
that launchers running side by side never share one) with discovery kept on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)."""
from __future__ import annotations

import fcntl
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


DOMAIN_IDS = range(1, 101)       # ROS 2 domains a launcher may take (0 is everybody's default)
LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp"))


def hold_domain() -> tuple[int, object]:
    """A ROS 2 domain id no other launcher on this machine holds, and the open lock file that holds it."""
    for domain in DOMAIN_IDS:
        f = open(LOCK_DIR / f"safelang_ros2_domain_{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        return domain, f
    raise RuntimeError(f"every ROS 2 domain id in {DOMAIN_IDS.start}-{DOMAIN_IDS.stop - 1} is held by another launcher")


class RosProcesses:
    """The processes of one ROS world, their output in ``folder/NAME.log``; :meth:`close` stops them (SIGINT,
    then SIGKILL). ``version`` 1: a master on a free port (``rosmaster --core``, :attr:`master`); 2: a domain of
    its own (:attr:`domain`), discovery on loopback."""

    def __init__(self, folder: str | Path, startup_s: float = 20.0, version: int = 1) -> None:
        self.version, self.master, self.domain, self._domain_lock = version, None, None, None
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.procs: list[subprocess.Popen] = []
        common = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
        if version == 2:
            from safelang.ros import ros2_available

            if not ros2_available():
                from safelang.ros import ROS2_INSTALL_HINT

                raise RuntimeError(f"ROS 2 is not installed: {ROS2_INSTALL_HINT}")
            self.domain, self._domain_lock = hold_domain()
            self.env = {**os.environ, **common, "ROS_DOMAIN_ID": str(self.domain),
                        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOG_DIR": str(self.folder / "ros_log")}
            return
        from safelang.ros import require_ros

        require_ros()
        import rosgraph

        self.uri = f"http://127.0.0.1:{free_port()}"
        self.env = {**os.environ, **common, "ROS_MASTER_URI": self.uri, "ROS_HOSTNAME": "127.0.0.1",
                    "ROS_LOG_DIR": str(self.folder / "ros_log")}
        self.master = self.start("rosmaster", "--core", "-p", self.uri.rsplit(":", 1)[1], python=False)
        deadline = time.monotonic() + startup_s
        while not rosgraph.Master("/launch", master_uri=self.uri).is_online():
            if time.monotonic() > deadline or self.master.poll() is not None:
                self.close()
                raise RuntimeError(f"rosmaster did not come up at {self.uri} (see {self.folder / 'rosmaster.log'})")
            time.sleep(0.1)

    def start(self, *args: str, python: bool = True, name: str | None = None) -> subprocess.Popen:
        """``python -m ARGS`` (or the program ``ARGS``) against the master."""
        cmd = [sys.executable, "-m", *args] if python else list(args)
        out = open(self.folder / f"{name or args[0].replace('.', '_')}.log", "w")
        # a launcher started in the background of a script inherits an ignored SIGINT; the processes it starts
        # must still stop on the SIGINT close() sends (as roslaunch stops nodes)
        proc = subprocess.Popen(cmd, cwd=ROOT, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.procs.append(proc)
        return proc

    def robot(self, *args: str) -> Path:
        """``python -m safelang.ros_sim ARGS`` with a command log; returns the log's path."""
        log = self.folder / "commands.log"
        self.start("safelang.ros_sim", "--ros", str(self.version), "--command-log", str(log), *args)
        return log

    def teleop(self, *args: str) -> subprocess.Popen:
        """``python -m safelang.ros.teleop ARGS`` (a scripted nominal with ``--script FILE``)."""
        return self.start("safelang.ros.teleop", "--ros", str(self.version), *args, name="teleop")

    def node(self, out: str | Path, *overrides: str) -> subprocess.Popen:
        """``python -m safelang.run OVERRIDES`` writing into ``out``."""
        return self.start("safelang.run", f"hydra.run.dir={out}", *overrides, name="node")

    def say(self, text: str, after: float, topic: str = "/language_constraint",
            timeout: float = 300.0) -> subprocess.Popen:
        """``python -m safelang.ros.say TEXT`` in the background, said ``after`` [s] past the node's first
        ``/safelang/filter_state`` (its control loop runs) — independent of how long the process takes to start."""
        return self.start("safelang.ros.say", text, "--topic", topic, "--ros", str(self.version), "--start-on",
                          "/safelang/filter_state", "--after", str(after), "--timeout", str(timeout), name="say")

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in reversed(self.procs):
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        if self._domain_lock is not None:
            self._domain_lock.close()
            self._domain_lock = None

    def __enter__(self) -> "RosProcesses":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def received(log: Path) -> np.ndarray:
    """``(N, 3)`` wall time, v, ω of each ``cmd_vel`` a ``ros_sim --command-log`` received."""
    rows = [line.split() for line in log.read_text().splitlines() if line and not line.startswith("#")] \
        if log.is_file() else []
    return np.array(rows, dtype=float).reshape(-1, 3)


def injected(log: Path) -> dict[str, tuple[float, float]]:
    """Fault → (start, end) wall time, as the robot's command log marks them."""
    marks: dict[str, list[float]] = {}
    for line in log.read_text().splitlines():
        if line.startswith("# "):
            _, stamp, _, name = line.split()
            marks.setdefault(name, []).append(float(stamp))
    return {k: (v[0], v[1]) for k, v in marks.items() if len(v) == 2}


def wait_moving(log: Path, node: subprocess.Popen, timeout: float = 120.0) -> float:
    """Wall time of the first moving command the robot received (the node is driving)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        c = received(log)
        moving = c[np.abs(c[:, 1:]).max(1) > 1e-6] if len(c) else c
        if len(moving):
            return float(moving[0, 0])
        if node.poll() is not None:
            raise RuntimeError(f"the node exited ({node.returncode}) before driving")
        time.sleep(0.2)
    raise TimeoutError("the node never sent a moving command")
