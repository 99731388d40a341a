"""EKFNav speed: the SLAM wrapper against the unwrapped NavEnv, both backends, in the same run.

Each env replays the same recorded tour actions from the default start in turtlebot3_world (the tour
sees 4-9 landmarks per scan, so association and updates run as in real use). Table 1: steps per second
unwrapped and wrapped, the wrapper's own cost per step and its ratio to the unwrapped PyBullet step
(issue 4: the SLAM wrapper should cost no more than the PyBullet step itself), in turtlebot3_world and in
the same world without its pillars (where the default scan_match="auto" matches every scan against the
grid). Table 2: the wrapper's
pipeline split into its stages, timed on recorded frames.

Run: ``.venv/bin/python -m benchmarks slam_env``.
"""

from __future__ import annotations

import time

import numpy as np

from navgym.envs.nav_env import NavEnv
from navgym.envs.slam_wrapper import EKFSLAMWrapper, make_ekf_nav
from navgym.eval.tour import TOUR_GOALS, WaypointFollower, tour_waypoints
from navgym.slam.ekf import EKFSLAM

N_STEPS = 300
OPTIONS = {"start": (-2.0, -0.5, 0.0), "goal": TOUR_GOALS["turtlebot3_world"]}


WORLDS = ("turtlebot3_world", "turtlebot3_world-nopillars")


def _record_actions(n: int, world: str = "turtlebot3_world") -> list[np.ndarray]:
    env = make_ekf_nav(backend="kinematic", world=world)
    obs, _ = env.reset(seed=0, options=OPTIONS)
    f = WaypointFollower(tour_waypoints("turtlebot3_world"))
    f.reset(obs["pose"])
    out = []
    for _ in range(n):
        a = f.act(obs["pose"])
        out.append(a)
        obs, *_ = env.step(a)
    env.close()
    return out


def _rate(env: NavEnv | EKFSLAMWrapper, actions: list[np.ndarray], repeats: int = 2) -> float:
    """Best of ``repeats`` (the machine is shared: the best run is the least disturbed), steps per second."""
    best = 0.0
    for _ in range(repeats):
        env.reset(seed=0, options=OPTIONS)
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        best = max(best, len(actions) / (time.perf_counter() - t0))
    return best


def _stages(actions: list[np.ndarray]) -> dict[str, float]:
    """Mean ms per step of predict / extract / update / grid / observation on recorded frames."""
    env = make_ekf_nav(backend="kinematic", local_map_size=64)
    _, info = env.reset(seed=0, options=OPTIONS)
    frames = []
    for a in actions:
        env.step(a)
        fr = env.get_wrapper_attr("last_frame")
        frames.append({"wheel_ticks": fr.ticks, "scan": fr.scan, "valid": fr.valid})
    slam = EKFSLAM(info["start_pose"], env.ekf_config)
    grid = env.occupancy_grid
    t = dict.fromkeys(("predict", "extract", "update", "grid", "local_map 64x64"), 0.0)
    prev = frames[0]["wheel_ticks"]
    for o in frames[1:]:
        scan, valid = o["scan"].astype(np.float64), o["valid"].astype(bool)
        t0 = time.perf_counter()
        slam.predict(o["wheel_ticks"] - prev)
        t1 = time.perf_counter()
        dets = env.detect(scan, valid)
        t2 = time.perf_counter()
        slam.update(dets)
        t3 = time.perf_counter()
        grid.update(slam.pose, scan, valid)
        t4 = time.perf_counter()
        env._observation(o)  # the wrapper's own observation assembly (includes the local map patch)
        t5 = time.perf_counter()
        prev = o["wheel_ticks"]
        for k, dt in zip(t, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True):
            t[k] += dt
    env.close()
    n = len(frames) - 1
    return {k: 1e3 * v / n for k, v in t.items()} | {"landmarks": float(slam.n_landmarks)}


def main() -> None:
    actions = _record_actions(N_STEPS)
    rows = []
    for world in WORLDS:
        acts = actions if world == WORLDS[0] else _record_actions(N_STEPS, world)
        pybullet_step_ms = float("nan")
        for backend, env_id in (("pybullet", "EKFNav-v0"), ("kinematic", "EKFNavFast-v0")):
            bare = NavEnv(backend=backend, world=world)
            wrapped = make_ekf_nav(backend=backend, world=world)
            r_bare, r_wrapped = _rate(bare, acts), _rate(wrapped, acts)
            bare.close()
            wrapped.close()
            overhead_ms = 1e3 * (1.0 / r_wrapped - 1.0 / r_bare)
            if backend == "pybullet":
                pybullet_step_ms = 1e3 / r_bare
            rows.append((world, env_id, backend, r_bare, r_wrapped, overhead_ms, overhead_ms / pybullet_step_ms))
    print(f"{N_STEPS} tour steps, best of 2\n")
    print("| world | env | backend | unwrapped NavEnv [steps/s] | wrapped [steps/s] | wrapper cost [ms/step] | "
          "wrapper cost / unwrapped PyBullet step |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for world, env_id, backend, rb, rw, oh, ratio in rows:
        print(f"| {world} | {env_id} | {backend} | {rb:.0f} | {rw:.0f} | {oh:.2f} | {ratio:.2f} (target <= 1) |")
    st = _stages(actions)
    print(f"\nWrapper stages on recorded frames (kinematic run, {st.pop('landmarks'):.0f} landmarks in the map)\n")
    print("| stage | ms/step |")
    print("|---|---|")
    for k, v in st.items():
        print(f"| {k} | {v:.3f} |")
    print(f"| total | {sum(st.values()):.3f} |")


if __name__ == "__main__":
    main()
