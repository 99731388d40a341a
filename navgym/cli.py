"""The ``navgym`` command. Each subcommand imports its module only when it runs."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="navgym", description=__doc__)
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="the main job: SLAM + navigation on the default world, plots + report")
    d.add_argument("--out", default="reports/demo", help="report folder")
    d.add_argument("--world", default="turtlebot3_world")
    d.add_argument("--backend", default="pybullet", choices=["pybullet", "kinematic"])
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--minutes", type=float, default=5.0, help="simulated minutes of the SLAM tour")
    d.add_argument("--goals", type=int, default=None, help="how many of the demo goals to visit (default: all)")
    d.add_argument("--planner-pairs", type=int, default=50, help="start-goal pairs per map in the planner comparison")
    d.set_defaults(module="navgym.eval.demo")

    pl = sub.add_parser("planners", help="compare A*, Dijkstra and RRT on SLAM and random maps")
    pl.add_argument("--out", default="reports/planners")
    pl.add_argument("--pairs", type=int, default=50, help="start-goal pairs per map")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--map-yaml", default=None, help="a SLAM map (map_server YAML), e.g. the demo's map.yaml")
    pl.set_defaults(module="navgym.eval.planner_compare")

    se = sub.add_parser("slam-eval", help="SLAM vs odometry over seeded tours (ATE, ANEES, landmarks, map IoU)")
    se.add_argument("--seeds", type=int, default=10)
    se.add_argument("--minutes", type=float, default=5.0)
    se.add_argument("--backend", default="pybullet", choices=["pybullet", "kinematic"])
    se.add_argument("--world", default="turtlebot3_world")
    se.add_argument("--out", default=None, help="also write slam_eval.md here")
    se.set_defaults(module="navgym.eval.acceptance", entry="run_slam_eval")

    nv = sub.add_parser("navigate", help="PlannerAgent on seeded episodes: success, collisions, SPL, plan times")
    nv.add_argument("--episodes", type=int, default=50)
    nv.add_argument("--planners", default="astar,dijkstra,rrt")
    nv.add_argument("--env", default="EKFNav-v0")
    nv.add_argument("--world", default="turtlebot3_world")
    nv.add_argument("--seed", type=int, default=0)
    nv.add_argument("--out", default=None, help="also write navigate.md/json here")
    nv.set_defaults(module="navgym.eval.acceptance", entry="run_navigate")

    r = sub.add_parser("real", help="the physical TurtleBot3")
    rsub = r.add_subparsers(dest="real_command", required=True)
    rc = rsub.add_parser("check", help="ping the OpenCR, print firmware/battery/IMU, spin the lidar")
    rc.add_argument("--opencr-port", default="/dev/ttyACM0")
    rc.add_argument("--lidar-port", default="/dev/ttyUSB0")
    rc.add_argument("--scans", type=int, default=5)
    rc.set_defaults(module="navgym.real.check")

    t = sub.add_parser("train", help="train the SB3 baseline (extra: rl)")
    t.add_argument("--algo", default="ppo", choices=["ppo", "sac"])
    t.add_argument("--env", default="EKFNavFast-v0")
    t.add_argument("--timesteps", type=int, default=200_000)
    t.add_argument("--n-envs", type=int, default=2)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--hyperparams", default=None, help="RL Zoo-style YAML (default: the packaged one)")
    t.add_argument("--out", default="runs/ppo")
    t.set_defaults(module="navgym.agents.train")

    e = sub.add_parser("evaluate", help="evaluate a saved SB3 model")
    e.add_argument("model")
    e.add_argument("--env", default="EKFNavFast-v0")
    e.add_argument("--episodes", type=int, default=20)
    e.add_argument("--seed", type=int, default=1000)
    e.set_defaults(module="navgym.agents.train", entry="evaluate")

    c = sub.add_parser("compare", help="score every agent on the same seeded episode suite")
    c.add_argument("--out", default="reports/compare")
    c.add_argument("--episodes", type=int, default=100)
    c.add_argument("--agents", default="astar,dijkstra,rrt", help="comma list; 'sb3:PATH' adds a model")
    c.add_argument("--backend", default="kinematic", choices=["pybullet", "kinematic"])
    c.add_argument("--workers", type=int, default=2)
    c.add_argument("--ray", default=None, metavar="ADDRESS", help="run the episodes as Ray tasks")
    c.add_argument("--seed", type=int, default=0)
    c.set_defaults(module="navgym.eval.compare")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    mod = importlib.import_module(args.module)
    return int(getattr(mod, getattr(args, "entry", "run"))(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
