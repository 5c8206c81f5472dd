"""Give the robot a language command over ROS: ``python -m safelang.ros.say "avoid the rug" [--topic T]``
publishes one ``std_msgs/String`` on the language topic (default ``/language_constraint``) and waits until a
subscriber (the node) has it — what ``rostopic pub -1`` does, without ROS's command-line tools."""
from __future__ import annotations

import argparse
import sys
import time


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("text", help="the command, as a person would say it")
    ap.add_argument("--topic", default="/language_constraint")
    ap.add_argument("--timeout", type=float, default=10.0, help="s to wait for a subscriber")
    args = ap.parse_args(argv)
    from safelang.ros import RosUnavailableError, require_ros

    try:
        rospy = require_ros()
    except RosUnavailableError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    import rosgraph
    from std_msgs.msg import String

    if not rosgraph.Master("/safelang_say").is_online():
        print(f"error: no ROS master at {rosgraph.get_master_uri()}", file=sys.stderr)
        raise SystemExit(2)
    rospy.init_node("safelang_say", anonymous=True, disable_signals=True)
    pub = rospy.Publisher(args.topic, String, queue_size=1, latch=True)
    deadline = time.monotonic() + args.timeout
    while pub.get_num_connections() == 0:
        if time.monotonic() > deadline:
            print(f"error: nothing subscribes to {args.topic} (is the node running?)", file=sys.stderr)
            raise SystemExit(1)
        time.sleep(0.05)
    pub.publish(String(data=args.text))
    time.sleep(0.5)                                 # let the message leave before the node shuts down
    print(f"said {args.text!r} on {args.topic}")


if __name__ == "__main__":
    main()
