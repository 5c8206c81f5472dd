"""Drive a robot by hand with safelang's filter underneath (filter-only mode, ``planner=external``), and type
language commands beside it:

    python -m safelang.ros.teleop [--ros 1|2] [--topic /cmd_vel_nav] [--v-max 0.5] [--w-max 1.0] [--stamped]

Keys: ``w`` / ``x`` (or ↑ / ↓) speed up / slow down by ``--v-step``, ``a`` / ``d`` (or ← / →) turn left / right
by ``--w-step``, ``s`` or space: stop, ``:`` or Enter: type a command (Enter sends it on ``--language-topic``),
``q`` or Ctrl-C: stop and quit. The nominal ``(v, ω)`` is published at ``--rate`` Hz all the time (the node
counts a nominal older than ``planner.max_age_s`` as a stop), a stop last.

``--script FILE`` replays a nominal instead of the keyboard: a YAML list of ``{for: S, v: M/S, w: RAD/S}``
segments and ``{say: TEXT}`` commands, in order, timed from the moment the node subscribes to ``--topic`` — or,
with ``--start-on TOPIC``, from the first ``std_msgs/String`` on that topic (``/safelang/filter_state``: the
node's control loop has started) — for tests, demos and benchmarks.
"""
from __future__ import annotations

import argparse
import os
import select
import sys
import threading
import time
from dataclasses import dataclass

import yaml

from safelang.ros.transport import wait_for_node

ARROWS = {"\x1b[A": "w", "\x1b[B": "x", "\x1b[D": "a", "\x1b[C": "d"}


@dataclass
class Drive:
    """The nominal a person is giving: forward speed ``v`` [m/s] and turn rate ``w`` [rad/s] in the box
    ``0 ≤ v ≤ v_max``, ``|w| ≤ w_max``."""

    v_max: float
    w_max: float
    v_step: float = 0.1
    w_step: float = 0.25
    v: float = 0.0
    w: float = 0.0

    def key(self, key: str) -> bool:
        """Apply one key (module docstring); ``False`` for the quit key."""
        key = ARROWS.get(key, key)
        if key == "q":
            self.v = self.w = 0.0
            return False
        if key == "w":
            self.v = min(self.v_max, round(self.v + self.v_step, 6))
        elif key == "x":
            self.v = max(0.0, round(self.v - self.v_step, 6))
        elif key == "a":
            self.w = min(self.w_max, round(self.w + self.w_step, 6))
        elif key == "d":
            self.w = max(-self.w_max, round(self.w - self.w_step, 6))
        elif key in ("s", " "):
            self.v = self.w = 0.0
        return True


def split_keys(text: str) -> list[str]:
    """The keys in what one read of the terminal returned: single characters and arrow-key sequences."""
    keys, k = [], 0
    while k < len(text):
        step = 3 if text[k:k + 3] in ARROWS else 1
        keys.append(text[k:k + step])
        k += step
    return keys


def read_script(path: str) -> list[dict]:
    """The segments of a ``--script`` file (module docstring), checked (:class:`ValueError`, one line)."""
    try:
        entries = yaml.safe_load(open(path)) or []
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"--script {path}: {' '.join(str(e).split())}") from None
    for e in entries:
        drive = isinstance(e, dict) and set(e) == {"for", "v", "w"} and all(
            isinstance(e[k], (int, float)) for k in ("for", "v", "w")) and e["for"] >= 0
        say = isinstance(e, dict) and set(e) == {"say"} and isinstance(e["say"], str)
        if not (drive or say):
            raise ValueError(f"--script {path}: each entry is {{for: S, v: M/S, w: RAD/S}} or {{say: TEXT}}, got {e!r}")
    return entries


class Teleop:
    """Publishes :attr:`drive` on ``topic`` at ``rate`` Hz from a thread of its own; :meth:`say` sends a command."""

    def __init__(self, ros, drive: Drive, topic: str, language_topic: str, rate: float, stamped: bool) -> None:
        self.ros, self.drive, self.stamped, self.period = ros, drive, stamped, 1.0 / rate
        self.nominal = ros.publisher(topic, "TwistStamped" if stamped else "Twist", "reliable")
        self.language = ros.publisher(language_topic, "String", "reliable")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="teleop")

    def message(self, v: float, w: float):
        from safelang.ros import convert as cv

        twist = cv.twist(v, w)
        if not self.stamped:
            return twist
        return self.ros.msg.TwistStamped(header=cv.header(self.ros.now(), "base_link"), twist=twist)

    def _run(self) -> None:
        tick = time.monotonic()
        while not self._stop.is_set():
            self.nominal.publish(self.message(self.drive.v, self.drive.w))
            tick += self.period
            self._stop.wait(max(0.0, tick - time.monotonic()))

    def start(self) -> None:
        self._thread.start()

    def say(self, text: str) -> None:
        if text.strip():
            self.language.publish(self.ros.msg.String(data=text.strip()))

    def close(self) -> None:
        """Stop publishing; the last nominal sent is a stop (three times, a period apart)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        for _ in range(3):
            self.nominal.publish(self.message(0.0, 0.0))
            time.sleep(self.period)


def play(teleop: Teleop, script: list[dict]) -> None:
    """Drive ``script`` (module docstring)."""
    for entry in script:
        if "say" in entry:
            teleop.say(entry["say"])
            continue
        teleop.drive.v, teleop.drive.w = float(entry["v"]), float(entry["w"])
        time.sleep(float(entry["for"]))


def keyboard(teleop: Teleop, stream=sys.stdin, out=sys.stderr) -> None:
    """Read keys from the terminal ``stream`` until ``q`` (module docstring)."""
    import termios
    import tty

    fd = stream.fileno()
    cooked = termios.tcgetattr(fd)
    out.write(__doc__.split("\n\n")[2].replace("\n", " ") + "\n")
    try:
        tty.setcbreak(fd)
        while True:
            if not select.select([fd], [], [], 0.1)[0]:
                continue
            for key in split_keys(os.read(fd, 64).decode(errors="ignore")):
                if key in (":", "\n", "\r"):
                    termios.tcsetattr(fd, termios.TCSADRAIN, cooked)
                    out.write("command> ")
                    out.flush()
                    teleop.say(stream.readline())
                    tty.setcbreak(fd)
                    continue
                if not teleop.drive.key(key):
                    return
                out.write(f"\rv = {teleop.drive.v:.2f} m/s, ω = {teleop.drive.w:+.2f} rad/s   ")
                out.flush()
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, cooked)
        out.write("\n")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ros", type=int, choices=(1, 2), default=1, help="the ROS version (default 1)")
    ap.add_argument("--topic", default="/cmd_vel_nav", help="where the nominal goes (env.topics.nominal_in)")
    ap.add_argument("--language-topic", default="/language_constraint")
    ap.add_argument("--rate", type=float, default=10.0, help="Hz the nominal is published at")
    ap.add_argument("--v-max", type=float, default=0.5)
    ap.add_argument("--w-max", type=float, default=1.0)
    ap.add_argument("--v-step", type=float, default=0.1)
    ap.add_argument("--w-step", type=float, default=0.25)
    ap.add_argument("--stamped", action="store_true", help="publish geometry_msgs/TwistStamped")
    ap.add_argument("--script", default=None, help="replay a nominal from a YAML file (module docstring)")
    ap.add_argument("--start-on", default=None, help="--script: start at the first message on this String topic")
    ap.add_argument("--wait", type=float, default=120.0, help="s to wait for the node (--script)")
    args = ap.parse_args(argv)
    from safelang.ros import RosUnavailableError
    from safelang.ros.connect import connect

    try:
        script = None if args.script is None else read_script(args.script)
        if not args.rate > 0 or not args.v_max >= 0 or not args.w_max >= 0:
            raise ValueError("--rate must be > 0, --v-max and --w-max ≥ 0")
        if script is None and not sys.stdin.isatty():
            raise ValueError("the keyboard teleop needs a terminal (or --script FILE)")
        ros = connect(args.ros, "safelang_teleop", anonymous=True)
    except (ValueError, RosUnavailableError, ConnectionError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    teleop = Teleop(ros, Drive(args.v_max, args.w_max, args.v_step, args.w_step), args.topic, args.language_topic,
                    args.rate, args.stamped)
    try:
        if script is not None:
            wait_for_node(ros, teleop.nominal, args.topic, args.start_on, args.wait)
        teleop.start()
        play(teleop, script) if script is not None else keyboard(teleop)
    except KeyboardInterrupt:
        pass
    except TimeoutError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(1) from None
    finally:
        teleop.close()
        ros.close()


if __name__ == "__main__":
    main()
