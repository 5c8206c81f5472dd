"""The control rate a robot gets over ROS: ``cmd_vel`` messages received per wall second, while value updates
compute beside the loop.

    python benchmarks/ros_rate.py [--ros 1|2] [--json out.json] [--docs [PAGE]] [--command TEXT] [override ...]

Runs the set-up of the end-to-end test (tests/test_ros.py) over ROS 1 (a real master) or ROS 2 (a DDS domain of
its own, discovery on loopback): the simulator behind ROS (``python -m safelang.ros_sim --ros V config=hardware``)
and the node (``python -m safelang.run config=hardware env=ros_sim`` or ``env=ros2_sim``), the command said on
the language topic ``--after`` seconds into the control loop. Prints, per second from the
first moving command to the node's last, the messages the robot received, their share of the control rate, and
whether a value update was computing in that second; then the watchdog's stand-ins while driving (the loop
silent for longer than ``env.faults.command_timeout``). Extra arguments are Hydra overrides for the node.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from safelang.publish import write_block  # noqa: E402
from safelang.ros.launch import RosProcesses, received, wait_moving  # noqa: E402

NODE = ["config=hardware", "commands=[]", "output.progress=false"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="default benchmarks/results/ros_rate.json (ROS 2: ros2_rate)")
    ap.add_argument("--command", default="Avoid the area surrounded by caution tape")
    ap.add_argument("--docs", type=Path, nargs="?", const=ROOT / "docs" / "robot.md", default=None,
                    help="also write the table into docs/robot.md (its ros_rate / ros2_rate block)")
    ap.add_argument("--after", type=float, default=2.0, help="s after the control loop starts to say it")
    ap.add_argument("--ros", type=int, choices=(1, 2), default=1, help="the ROS version (default 1)")
    args, overrides = ap.parse_known_args(argv)
    if args.json is None:
        args.json = ROOT / "benchmarks" / "results" / ("ros_rate.json" if args.ros == 1 else "ros2_rate.json")
    folder = Path(tempfile.mkdtemp(prefix="ros_rate_"))
    with RosProcesses(folder, version=args.ros) as ros:
        log = ros.robot("config=hardware")
        node = ros.node(folder / "node", *NODE, "env=ros_sim" if args.ros == 1 else "env=ros2_sim", *overrides)
        ros.say(args.command, after=args.after)
        wait_moving(log, node)
        code = node.wait(300)
        time.sleep(0.5)
    results = json.loads((folder / "node" / "results.json").read_text())
    if code != 0:
        print(f"the node exited with {code}; see {folder / 'node.log'}")
    dt = float(next((o.split("=")[1] for o in overrides if o.startswith("sim.dt=")), 0.1))
    rate = 1.0 / dt
    start = results["clock_started_unix"]
    c = received(log)
    moving = c[np.abs(c[:, 1:]).max(1) > 1e-6]
    t0, t1 = moving[0, 0], start + results["steps"] * dt
    updates = [(start + u["requested_t"], start + (u["published_t"] if u["published_t"] is not None else results["steps"] * dt))
               for u in results["value_updates"]]
    rows = []
    print("second | cmd_vel received | % of the control rate | value update computing")
    print("--- | --- | --- | ---")
    for k in range(int(np.floor(t1 - t0))):
        a, b = t0 + k, t0 + k + 1
        n = int(((c[:, 0] >= a) & (c[:, 0] < b)).sum())
        busy = any(u0 < b and u1 > a for u0, u1 in updates)
        rows.append({"second": k, "messages": n, "share": n / rate, "update_computing": busy})
        print(f"{k} | {n} | {100 * n / rate:.0f} % | {'yes' if busy else ''}")
    shares = np.array([r["share"] for r in rows])
    busy = np.array([r["update_computing"] for r in rows], bool)
    watchdog = [f for f in results["faults"] if f["fault"] and "watchdog" in f["fault"] and f["t"] > 0]   # driving
    summary = {"seconds": len(rows), "min_share": float(shares.min()) if len(rows) else None,
               "min_share_while_updating": float(shares[busy].min()) if busy.any() else None,
               "seconds_below_90": int((shares < 0.9).sum()), "watchdog_stops": len(watchdog),
               "reached_goal": results["reached_goal"], "abides": results["abides"],
               "brt_update_s": results["brt_update_s"], "real_time_factor": results["real_time_factor"]}
    summary["deadline"] = results["deadline"]
    out = {"ros": args.ros, "rate_hz": rate, "rows": rows, "summary": summary, "overrides": overrides}
    text = render(out)
    print("\n" + text)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2))
    if args.docs is not None:
        write_block(args.docs, "ros_rate" if args.ros == 1 else "ros2_rate", text,
                    shlex.join(["python", "benchmarks/ros_rate.py", *(sys.argv[1:] if argv is None else argv)]))
    return out


def render(out: dict) -> str:
    """The documentation's form of a run (``out``: what ``--json`` writes): each second's messages, the shares
    while an update computes and while none does, and one line of what else happened."""
    rows, summary, rate = out["rows"], out["summary"], out.get("rate_hz", 10.0)
    shares = np.array([r["share"] for r in rows])
    busy = np.array([r["update_computing"] for r in rows], bool)
    lines = [f"**ROS {out['ros']}**, second by second (messages received; * = a value update computing): "
             + " ".join(f"{r['messages']}{'*' if r['update_computing'] else ''}" for r in rows), "",
             "while | seconds | lowest | median | below 90 %", "--- | --- | --- | --- | ---"]
    for name, mask in (("a value update computes", busy), ("no update computes", ~busy)):
        if mask.any():
            lines.append(f"{name} | {int(mask.sum())} | {100 * shares[mask].min():.0f} % | "
                         f"{100 * np.median(shares[mask]):.0f} % | {int((shares[mask] < 0.9).sum())}")
    during = summary["min_share_while_updating"]
    d = summary.get("deadline")
    lines += ["", f"{len(rows)} s driving: lowest {100 * summary['min_share']:.0f} % of {rate:g} Hz "
              f"({'n/a' if during is None else f'{100 * during:.0f} %'} while an update computed), "
              f"{summary['seconds_below_90']} s below 90 %, {summary['watchdog_stops']} watchdog stops while driving; "
              f"reached_goal={summary['reached_goal']} abides={summary['abides']}; value updates "
              f"{', '.join(f'{s:.1f}' for s in summary['brt_update_s'])} s"
              + ("" if d is None else f"; loop step p50 {d['p50_ms']:.0f} ms / p99 {d['p99_ms']:.0f} ms, "
                                      f"{d['missed']} of {d['steps']} periods overran") + "."]
    return "\n".join(lines)


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
