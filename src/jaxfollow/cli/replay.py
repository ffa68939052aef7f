"""Replay a ROS 2 bag through a predictor and a follower, as the robot would have run them.

    jaxfollow replay recording/ --out replayed/ --policy hc --model stpotr-small
    jaxfollow replay zed_bag/ --out out/ --skeleton zed34 --skeleton-topic /zed/skeleton --policy lbgp

Reads the person's skeleton (``geometry_msgs/msg/PoseArray``, one pose a joint,
in the odometry's frame) and the robot's ``nav_msgs/msg/Odometry``; every
0.2 s runs the follower's control step and the predictor on the last 0.5 s;
writes an MCAP bag (Foxglove, or RViz through ``ros2 bag play``) with the
inputs and ``/person/prediction`` (``PoseArray``, 20 x 17 poses),
``/follow/goal`` (``PoseStamped``) and ``/cmd_vel`` (``Twist``).  The work is
``jaxfollow.rosbag.replay_bag`` (its docstring sketches the live ROS 2 node
around the same step).

``--set env.FIELD=VALUE`` changes the goal layer's world config (e.g. the planner).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path, help="the input rosbag2 folder (sqlite3 or MCAP)")
    ap.add_argument("--out", type=Path, required=True, help="the output bag folder (MCAP; must not exist)")
    ap.add_argument("--policy", default="hc", help="the follower: hc, lbgp, a folder, or stpotr[-guarded]:MODEL")
    ap.add_argument("--model", default="stpotr-small", help="the predictor of /person/prediction (a folder, a "
                                                              "shipped name or a .onnx file of `jaxfollow export`; "
                                                              "'none': no prediction topic)")
    ap.add_argument("--skeleton-topic", default="/person/skeleton")
    ap.add_argument("--odom-topic", default="/odom")
    ap.add_argument("--skeleton", default="h36m", help="the PoseArray's layout: h36m or a tracker's "
                                                        "(coco17, blazepose33, zed18, zed34, zed38, azure_kinect, "
                                                        "kinect_v2, openpose25)")
    ap.add_argument("--frame", default="z_up", help="a tracker layout's axes: z_up (default), camera, kinect2")
    ap.add_argument("--units", default="m", help="a tracker layout's units: m (default) or mm")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="env.FIELD=VALUE",
                    help="the goal layer's EnvConfig field (repeatable)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        from jaxfollow.cli.evaluate_follow import env_overrides
        from jaxfollow.rosbag import replay_bag

        cfg = env_overrides({"action": "goal"}, args.overrides)
        res = replay_bag(args.bag, args.out, policy=args.policy,
                         predictor=None if args.model == "none" else args.model,
                         skeleton_topic=args.skeleton_topic, odom_topic=args.odom_topic, layout=args.skeleton,
                         frame=args.frame, units=args.units, config=cfg, seed=args.seed,
                         progress=not args.no_progress)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: {res['steps']} control steps ({res['lost']} without a fresh skeleton), "
          f"{res['predictions']} predictions; topics {', '.join(res['topics'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
