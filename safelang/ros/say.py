"""Give the robot a language command over ROS: ``python -m safelang.ros.say "avoid the rug" [--topic T] [--ros 1|2]``
publishes one ``std_msgs/String`` on the language topic (default ``/language_constraint``) and waits until a
subscriber (the node) has it — what ``rostopic pub -1`` / ``ros2 topic pub --once`` do, without ROS's
command-line tools. With ``--start-on TOPIC`` it says it ``--after`` seconds after the first ``std_msgs/String``
on that topic (``/safelang/filter_state``: the node's control loop runs), for scripted runs."""
from __future__ import annotations

import argparse
import sys
import time


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("text", help="the command, as a person would say it")
    ap.add_argument("--topic", default="/language_constraint")
    ap.add_argument("--ros", type=int, choices=(1, 2), default=1, help="the ROS version (default 1)")
    ap.add_argument("--timeout", type=float, default=10.0, help="s to wait for a subscriber (and --start-on)")
    ap.add_argument("--start-on", default=None, help="say it after the first message on this String topic")
    ap.add_argument("--after", type=float, default=0.0, help="s to wait after --start-on's message")
    args = ap.parse_args(argv)
    from safelang.ros import RosUnavailableError
    from safelang.ros.connect import connect
    from safelang.ros.transport import wait_for_node

    try:
        ros = connect(args.ros, "safelang_say", anonymous=True)
    except (RosUnavailableError, ConnectionError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        pub = ros.publisher(args.topic, "String", "reliable")
        try:
            wait_for_node(ros, pub, args.topic, args.start_on, args.timeout)
        except TimeoutError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(1) from None
        time.sleep(max(0.2, args.after))            # ROS 2: the match is known here before the reader is ready
        pub.publish(ros.msg.String(data=args.text))
        time.sleep(0.5)                             # let the message leave before the process ends
        print(f"said {args.text!r} on {args.topic}")
    finally:
        ros.close()


if __name__ == "__main__":
    main()
