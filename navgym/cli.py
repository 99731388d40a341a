"""The ``navgym`` command. It owns argv, printing and exit codes: each subcommand checks its arguments, calls
one typed library function (imported only when it runs) and prints what that returns. A user error (a
missing file, an unknown world, a negative count, a bad agent spec, an unwritable output folder) ends with
one line on stderr and exit status 1; ``-v`` adds the traceback."""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from navgym import __version__

log = logging.getLogger("navgym.cli")

DEFAULT_WORLD = "turtlebot3_world"
BACKENDS = ("pybullet", "kinematic")
PLANNERS = "astar,dijkstra,rrt"


class UsageError(ValueError):
    """A command-line value that is out of range (reported as one line, exit status 1)."""


def _add_output_flags(p: argparse.ArgumentParser, *, suppress: bool) -> None:
    # on the subcommands the defaults are SUPPRESS, so `navgym -q demo` and `navgym demo -q` both work
    d: Callable[[Any], Any] = (lambda _v: argparse.SUPPRESS) if suppress else (lambda v: v)
    p.add_argument("-v", "--verbose", action="store_true", default=d(False), help="debug logging and tracebacks")
    p.add_argument("-q", "--quiet", action="store_true", default=d(False), help="warnings only, no progress bars")
    p.add_argument("--no-progress", action="store_true", default=d(False), help="no progress bars")


def _add_scene(p: argparse.ArgumentParser, *, backend: str | None, world: bool = True, seed: int = 0) -> None:
    """The options shared by every command that runs episodes: ``--world``, ``--backend``, ``--seed``."""
    if world:
        p.add_argument("--world", default=DEFAULT_WORLD, help="world name, e.g. turtlebot3_world, stage, random-7")
    if backend is not None:
        p.add_argument("--backend", default=backend, choices=BACKENDS, help="simulator (default: %(default)s)")
    p.add_argument("--seed", type=int, default=seed, help="first seed (default: %(default)s)")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="navgym", description="TurtleBot3 navigation research: SLAM, planning, agents")
    p.add_argument("--version", action="version", version=f"navgym {__version__}")
    _add_output_flags(p, suppress=False)
    common = argparse.ArgumentParser(add_help=False)
    _add_output_flags(common, suppress=True)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def cmd(name: str, help_: str, run: Callable[[argparse.Namespace], tuple[str, int]]) -> argparse.ArgumentParser:
        sp = sub.add_parser(name, help=help_, description=help_, parents=[common])
        sp.set_defaults(run=run)
        return sp

    d = cmd("demo", "the main job: SLAM + navigation on the default world, plots + report", _demo)
    d.add_argument("--out", default="reports/demo", help="report folder (default: %(default)s)")
    _add_scene(d, backend="pybullet")
    d.add_argument("--minutes", type=float, default=5.0, help="simulated minutes of the SLAM tour")
    d.add_argument("--goals", type=int, default=None, help="how many of the demo goals to visit (default: all)")
    d.add_argument("--planner-pairs", type=int, default=50, help="start-goal pairs per map in the planner comparison")
    d.add_argument("--mcap", default=None, metavar="BAG", help="also record the run as a rosbag2/MCAP folder")

    pl = cmd("planners", "compare A*, Dijkstra and RRT on SLAM and random maps", _planners)
    pl.add_argument("--out", default="reports/planners")
    pl.add_argument("--pairs", type=int, default=50, help="start-goal pairs per map")
    _add_scene(pl, backend=None, world=False)
    pl.add_argument("--map-yaml", default=None, help="a SLAM map (map_server YAML), e.g. the demo's map.yaml")

    se = cmd("slam-eval", "SLAM vs odometry over seeded tours (ATE, ANEES, landmarks, map IoU)", _slam_eval)
    se.add_argument("--seeds", type=int, default=10, help="tours, seeded 0..N-1")
    se.add_argument("--minutes", type=float, default=5.0)
    _add_scene(se, backend="pybullet")
    se.add_argument("--out", default=None, help="also write slam_eval.md here (with --matrix: stress.csv, stress.md)")
    se.add_argument("--sensing", default=None, help="sensing profile(s), comma list (default: the env's; matrix: all)")
    se.add_argument(
        "--scan-match",
        choices=("auto", "on", "off"),
        default=None,
        help="fuse scan-to-map matches (SlamSettings.scan_match; default: auto, where landmarks do not localise)",
    )
    se.add_argument("--matrix", action="store_true", help="stress matrix: sensing x worlds x backends x seeds")
    se.add_argument(
        "--blackout", type=float, default=None, metavar="MIN", help="blackout test: MIN minutes without scans"
    )
    se.add_argument("--worlds", default=None, help="matrix worlds, comma list (default: with and without pillars)")
    se.add_argument("--backends", default=None, help="matrix backends, comma list (default: kinematic,pybullet)")
    se.add_argument("--jobs", type=int, default=2, help="matrix worker processes (default: %(default)s)")

    nv = cmd("navigate", "PlannerAgent on seeded episodes: success, collisions, SPL, plan times", _navigate)
    nv.add_argument("--episodes", type=int, default=50)
    nv.add_argument("--planners", default=PLANNERS, help="comma list (default: %(default)s)")
    _add_scene(nv, backend="pybullet")
    nv.add_argument("--out", default=None, help="also write navigate.md/json here")
    nv.add_argument("--mcap", default=None, metavar="BAG", help="also record every episode as a rosbag2/MCAP folder")

    rp = cmd("replay", "SLAM over a recorded log (rosbag2/MCAP, ROS 1 bag, CARMEN, Mines, CMU Wean)", _replay)
    rp.add_argument("source", help="a bag folder or file, a CARMEN log (.gz too), a Mines .dat or a CMU Wean log")
    rp.add_argument("--out", default="reports/replay", help="report folder (default: %(default)s)")
    rp.add_argument(
        "--rate", type=float, default=None, help="replay at this multiple of real time (default: full speed)"
    )
    rp.add_argument("--mcap", default=None, metavar="BAG", help="also write the replay as a rosbag2/MCAP folder")

    r = sub.add_parser("real", help="the physical TurtleBot3", parents=[common])
    rsub = r.add_subparsers(dest="real_command", required=True, metavar="COMMAND")
    rc = rsub.add_parser("check", help="ping the OpenCR, print firmware/battery/IMU, spin the lidar", parents=[common])
    rc.add_argument("--opencr-port", default="/dev/ttyACM0")
    rc.add_argument("--lidar-port", default="/dev/ttyUSB0")
    rc.add_argument("--scans", type=int, default=5)
    rc.set_defaults(run=_real_check)

    t = cmd("train", "train the SB3 baseline (extra: rl)", _train)
    t.add_argument("--algo", default="ppo", choices=["ppo", "sac", "ppo-map"], help="ppo-map: the CNN map policy")
    t.add_argument("--env", default="EKFNavFast-v0", help="env id (its entry in the hyperparameter YAML)")
    t.add_argument("--timesteps", type=int, default=200_000)
    t.add_argument("--n-envs", type=int, default=2)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--hyperparams", default=None, help="RL Zoo-style YAML (default: the packaged one)")
    t.add_argument("--out", default="runs/ppo")
    t.add_argument("--train-seeds", default=None, metavar="START:STOP", help="ppo-map: suite training seed range")
    t.add_argument("--time-limit-min", type=float, default=None, help="ppo-map: stop (and save) after this long")
    t.add_argument("--resume", default=None, metavar="DIR", help="ppo-map: continue from a run's checkpoint folder")

    e = cmd("evaluate", "evaluate a saved SB3 model (extra: rl)", _evaluate)
    e.add_argument("model", help="a `navgym train` output folder")
    e.add_argument("--episodes", type=int, default=20)
    _add_scene(e, backend="kinematic", seed=1000)

    c = cmd("compare", "score every agent on the same seeded episode suite", _compare)
    c.add_argument("--out", default="reports/compare")
    c.add_argument("--episodes", type=int, default=None, help="episodes (default: 100; not with --suite)")
    c.add_argument("--agents", default=PLANNERS, help="comma list; 'gt-astar' uses true poses, 'sb3:PATH' a model")
    _add_scene(c, backend="kinematic", world=False)
    c.add_argument("--workers", type=int, default=2, help="worker processes")
    c.add_argument("--ray", default=None, metavar="ADDRESS", help="run the episodes as Ray tasks ('local': here)")
    c.add_argument("--suite", action="store_true", help="the scenario suite's held-out episodes, a table per family")
    c.add_argument("--families", default=None, help="with --suite: comma list (default: all; see navgym scenarios)")
    c.add_argument("--episodes-per-family", type=int, default=None, help="with --suite (default: 10)")
    c.add_argument("--reference", default=None, help="with --suite: agent the paired tests compare against (astar)")
    c.add_argument("--model", default=None, metavar="DIR", help="with --suite: the ppo-map agent's model folder")

    sc = cmd("scenarios", "list the scenario suite's families; --family/--seed/--png: one episode", _scenarios)
    sc.add_argument("--family", default=None, help="describe one episode of this family")
    sc.add_argument("--seed", type=int, default=None, help="episode seed (default: the first held-out seed)")
    sc.add_argument("--png", default=None, metavar="FILE", help="draw the episode (world, start, goal) into FILE")
    return p


# ---------------------------------------------------------------------------------------------- checks
# option -> the least value it takes, checked for every command that has the option (before anything runs)
MINIMUM = {"episodes": 1, "seeds": 1, "pairs": 1, "goals": 1, "planner_pairs": 0, "workers": 1, "jobs": 1}
MINIMUM |= {"timesteps": 1, "n_envs": 1, "scans": 1, "episodes_per_family": 1}
POSITIVE = ("minutes",)  # finite and > 0


def _check(args: argparse.Namespace) -> None:
    """Every count, duration and world name of ``args``: a UsageError / ValueError naming the option."""
    for name, least in MINIMUM.items():
        v = getattr(args, name, None)
        if v is not None and v < least:
            raise UsageError(f"--{name.replace('_', '-')} must be >= {least}, got {v}")
    for name in POSITIVE:
        v = getattr(args, name, None)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name} must be a finite number > 0, got {v}")
    mcap = getattr(args, "mcap", None)
    if mcap is not None:
        from pathlib import Path

        if Path(mcap).exists():
            raise UsageError(f"--mcap {mcap!r} exists; rosbag2 writes a new folder")
    if getattr(args, "world", None) is not None:
        from navgym.worlds import make_world  # pure data: cheap, and raises ValueError naming the choices

        make_world(args.world)


def _list(value: str, what: str) -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise UsageError(f"--{what} is empty: give a comma list")
    return items


def _kw(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """The named options as keyword arguments, plus ``progress`` (off with --quiet / --no-progress)."""
    return {n: getattr(args, n) for n in names} | {"progress": not (args.quiet or args.no_progress)}


# ---------------------------------------------------------------------------------------------- commands
# Each returns (what to print on stdout, exit status).
def _demo(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.eval.demo import run_demo

    report = run_demo(args.out, **_kw(args, "world", "backend", "seed", "minutes", "goals", "planner_pairs", "mcap"))
    return f"report: {report}" + ("" if args.mcap is None else f"\nrosbag2/MCAP: {args.mcap}"), 0


def _planners(args: argparse.Namespace) -> tuple[str, int]:
    from pathlib import Path

    from navgym.eval.outputs import writable_dir
    from navgym.eval.planner_compare import compare, markdown_table

    if args.map_yaml is not None and not Path(args.map_yaml).is_file():
        raise FileNotFoundError(f"--map-yaml {args.map_yaml!r}: no such file")
    rows = compare(writable_dir(args.out), args.pairs, args.seed, **_kw(args, "map_yaml"))
    return markdown_table(rows), 0


def _slam_eval(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.eval.acceptance import slam_eval_report, stress_matrix_report

    slam = {"scan_match": args.scan_match} if args.scan_match else {}
    if args.blackout is not None:
        from navgym.eval.blackout import blackout_report

        if args.matrix:
            raise UsageError("--blackout and --matrix are separate tests")
        env = slam | ({"sensing": args.sensing} if args.sensing else {})
        text, ok = blackout_report(
            args.seeds, args.blackout, first_seed=args.seed, **_kw(args, "backend", "world"), **env
        )
        return text, 0 if ok else 1
    if args.matrix:
        opt = {k: _list(getattr(args, k), k) for k in ("sensing", "worlds", "backends") if getattr(args, k)}
        rep = stress_matrix_report(
            args.seeds, args.minutes, first_seed=args.seed, jobs=args.jobs, slam=slam, **opt, **_kw(args, "out")
        )
        return rep.text, 0 if rep.passed else 1
    if args.worlds or args.backends:
        raise UsageError("--worlds and --backends need --matrix (a single evaluation takes --world and --backend)")
    env = slam | ({"sensing": args.sensing} if args.sensing else {})
    rep = slam_eval_report(args.seeds, args.minutes, **_kw(args, "backend", "world", "out"), **env)
    return rep.text, 0 if rep.passed else 1


def _navigate(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.eval.acceptance import navigate_report
    from navgym.eval.episode import env_id_for

    planners = _list(args.planners, "planners")
    env_id = env_id_for(args.backend)
    return navigate_report(args.episodes, planners, env_id=env_id, **_kw(args, "world", "seed", "out", "mcap")), 0


def _train(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.agents.train import train_baseline

    opts = _kw(args, "timesteps", "n_envs", "seed", "out", "hyperparams")
    if args.algo == "ppo-map":
        return _train_map(args, opts)
    if args.train_seeds is not None or args.time_limit_min is not None or args.resume is not None:
        raise UsageError("--train-seeds, --time-limit-min and --resume: only with --algo ppo-map")
    res = train_baseline(args.env, args.algo, **opts)
    curve = "" if res.learning_curve is None else f" (learning curve {res.learning_curve}, "
    curve += "" if res.learning_curve is None else f"final success rate {res.final_success_rate:.2f})"
    return f"model saved to {res.model_path}{curve}", 0


def _train_map(args: argparse.Namespace, opts: dict[str, Any]) -> tuple[str, int]:
    seeds = None
    if args.train_seeds is not None:
        parts = args.train_seeds.split(":")
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
            raise UsageError(f"--train-seeds must be START:STOP (integers), got {args.train_seeds!r}")
        seeds = (int(parts[0]), int(parts[1]))
        from navgym.agents.map_policy import check_train_seeds  # before any env or model is built
        from navgym.scenarios import get_scenario, list_scenarios

        check_train_seeds(seeds, [get_scenario(f) for f in list_scenarios()])
    if args.time_limit_min is not None and not (math.isfinite(args.time_limit_min) and args.time_limit_min > 0):
        raise UsageError(f"--time-limit-min must be a finite number > 0, got {args.time_limit_min}")
    from navgym.agents.train import train_map_policy

    limit = None if args.time_limit_min is None else 60.0 * args.time_limit_min
    res = train_map_policy(args.env, train_seeds=seeds, time_limit_s=limit, resume=args.resume, **opts)
    return (
        f"model saved to {res.model_path} after {res.timesteps} steps ({res.steps_per_s:.1f} steps/s, "
        f"{res.episodes} episodes; curve {res.curve_csv}, {res.curve_png})"
    ), 0


def _evaluate(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.eval.acceptance import evaluate_model
    from navgym.eval.episode import env_id_for

    env_id = env_id_for(args.backend)
    return evaluate_model(args.model, args.episodes, env_id=env_id, **_kw(args, "world", "seed")), 0


def _compare(args: argparse.Namespace) -> tuple[str, int]:
    agents = _list(args.agents, "agents")
    opts = _kw(args, "backend", "workers") | {"ray_address": args.ray}
    suite_only = {"families": args.families, "episodes-per-family": args.episodes_per_family}
    suite_only["reference"] = args.reference
    suite_only["model"] = args.model
    if not args.suite:
        given = [f"--{k}" for k, v in suite_only.items() if v is not None]
        if given:
            raise UsageError(f"{', '.join(given)}: only with --suite")
        from navgym.eval.compare import run_compare

        episodes = 100 if args.episodes is None else args.episodes
        return run_compare(args.out, agents, episodes=episodes, seed=args.seed, **opts), 0
    if args.episodes is not None:
        raise UsageError("--suite takes --episodes-per-family, not --episodes")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0 (offset into the held-out seeds), got {args.seed}")
    from navgym.eval.suite_report import run_suite_compare

    families = None if args.families is None else _list(args.families, "families")
    n = 10 if args.episodes_per_family is None else args.episodes_per_family
    ref = "astar" if args.reference is None else args.reference
    return run_suite_compare(
        args.out, agents, families=families, per_family=n, first=args.seed, reference=ref, model_dir=args.model, **opts
    ), 0


def _scenarios(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.eval.scenario_report import render_scenario, scenarios_table

    if args.family is None:
        if args.seed is not None or args.png is not None:
            raise UsageError("--seed and --png need --family")
        return scenarios_table(), 0
    from navgym.scenarios import get_scenario

    seed = get_scenario(args.family).test_seeds.start if args.seed is None else args.seed
    return render_scenario(args.family, seed, args.png), 0


def _replay(args: argparse.Namespace) -> tuple[str, int]:
    from pathlib import Path

    from navgym.eval.outputs import writable_dir
    from navgym.eval.replay import replay_source, write_replay_report
    from navgym.replay import read_log

    if not Path(args.source).exists():
        raise FileNotFoundError(f"{args.source!r}: no such log")
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise UsageError(f"--rate must be a finite number > 0, got {args.rate}")
    out = writable_dir(args.out)
    log_ = read_log(args.source)
    bar = None
    if not (args.quiet or args.no_progress):
        from tqdm import tqdm

        bar = tqdm(total=len(log_.scans), unit="scan", desc=f"replay {log_.name}")
    try:
        result = replay_source(log_, rate=args.rate, mcap=args.mcap, progress=None if bar is None else _tick(bar))
    finally:
        if bar is not None:
            bar.close()
    s = write_replay_report(out, log_, result)
    lines = [
        f"{s['log']}: {s['scans']} scans, {s['log_duration_s']} s of log replayed in {s['replay_s']} s "
        f"({s['speedup']}x) through the {s['pipeline']}",
        f"leave-one-out map residual: SLAM {s['residual_slam_m']} m, odometry {s['residual_odometry_m']} m "
        f"(ratio {s['residual_ratio']}); map entropy SLAM {s['map_entropy_slam']}, "
        f"odometry {s['map_entropy_odometry']}",
        f"report: {out}",
    ]
    return "\n".join(lines), 0


def _tick(bar: Any) -> Callable[[int, int], None]:
    return lambda _i, _n: bar.update(1)


def _real_check(args: argparse.Namespace) -> tuple[str, int]:
    from navgym.real.check import run  # prints its own report as it goes (the devices answer one by one)

    return "", int(run(args) or 0)


# ---------------------------------------------------------------------------------------------- main
@contextlib.contextmanager
def _logging(args: argparse.Namespace) -> Iterator[None]:
    """Log to stderr through tqdm.write while progress bars draw, so a log line never splits a bar."""
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("navgym").setLevel(level)
    from tqdm.contrib.logging import logging_redirect_tqdm

    with logging_redirect_tqdm():
        yield


USER_ERRORS = (ValueError, OSError, ImportError)  # bad values, missing/unwritable files, a missing extra
EXTRAS = {"stable_baselines3": "rl", "torch": "rl", "ray": "ray", "dynamixel_sdk": "real", "serial": "real"}
EXTRAS |= {"rosbags": "ros"}


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``navgym`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    args = _parser().parse_args(argv)
    with _logging(args):
        try:
            _check(args)
            text, status = args.run(args)
        except USER_ERRORS as e:
            extra = EXTRAS.get((getattr(e, "name", None) or "").split(".")[0]) if isinstance(e, ImportError) else None
            if isinstance(e, ImportError) and extra is None:
                raise  # our own broken import: a bug, not a user error
            if args.verbose:
                log.exception("traceback")
            msg = " ".join((str(e) or type(e).__name__).split())  # one line
            if extra is not None:
                msg += f" (install the extra: pip install 'navgym[{extra}]')"
            print(f"navgym {args.command}: error: {msg}", file=sys.stderr)
            return 1
    if text:
        print(text)
    return status


if __name__ == "__main__":
    sys.exit(main())
