"""``navgym train``: the SB3 baseline from the command line (extra: rl)."""

from __future__ import annotations

import csv
import itertools
import json
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from stable_baselines3.common.callbacks import BaseCallback

if TYPE_CHECKING:
    from matplotlib.figure import Figure

log = logging.getLogger(__name__)

__all__ = ["TrainSummary", "learning_curve_png", "train_baseline"]


def _agg_figure(figsize: tuple[float, float]) -> Figure:
    """A figure on its own Agg canvas (object API: the caller's matplotlib backend and pyplot are untouched)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save_png(fig: Figure, out_png: Path, *, dpi: int) -> Path:
    fig.tight_layout()
    fig.savefig(out_png, dpi=dpi)
    return out_png


def learning_curve_png(eval_npz: Path, out_png: Path) -> Path:
    """Mean evaluation return and success rate against training steps, from EvalCallback's log. Drawn on an
    Agg canvas through the object API: the caller's matplotlib backend and pyplot figures are untouched."""
    data = np.load(eval_npz)
    steps, results = data["timesteps"], data["results"]
    fig = _agg_figure((7, 4))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(steps, results.mean(axis=1), "o-", color="tab:blue", label="mean return")
    ax.fill_between(steps, results.min(axis=1), results.max(axis=1), color="tab:blue", alpha=0.15)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("evaluation return", color="tab:blue")
    if "successes" in data.files and data["successes"].size:
        ax2 = ax.twinx()
        ax2.plot(steps, data["successes"].mean(axis=1), "s--", color="tab:green", label="success rate")
        ax2.set_ylim(-0.02, 1.02)
        ax2.set_ylabel("success rate", color="tab:green")
    ax.set_title("SB3 baseline learning curve")
    ax.grid(alpha=0.3)
    return _save_png(fig, out_png, dpi=120)


@dataclass(frozen=True)
class TrainSummary:
    model_path: Path
    learning_curve: Path | None  # learning_curve.png, when the run logged an evaluation
    final_success_rate: float  # of the last evaluation (NaN without one)


def train_baseline(
    env_id: str = "EKFNavFast-v0",
    algo: str = "ppo",
    *,
    timesteps: int = 200_000,
    n_envs: int = 2,
    seed: int = 0,
    out: str | Path = "runs/ppo",
    hyperparams: str | Path | None = None,
    progress: bool = True,
) -> TrainSummary:
    """Train with :func:`navgym.agents.sb3.train` (evaluating 20 times over the run, 10 episodes each) and
    draw ``learning_curve.png`` next to the model."""
    from navgym.agents.sb3 import train

    if timesteps < 1 or n_envs < 1:
        raise ValueError(f"timesteps and n_envs must be >= 1, got {timesteps} and {n_envs}")
    res = train(
        env_id,
        algo,
        timesteps=timesteps,
        n_envs=n_envs,
        seed=seed,
        out_dir=out,
        hyperparams=hyperparams,
        eval_freq=max(2_000, timesteps // 20),
        eval_episodes=10,
        progress=progress,
    )
    if res.eval_log is None:
        return TrainSummary(res.model_path, None, float("nan"))
    png = learning_curve_png(res.eval_log, Path(out) / "learning_curve.png")
    data = np.load(res.eval_log)
    sr = data["successes"].mean(axis=1) if data["successes"].size else np.zeros(1)
    return TrainSummary(res.model_path, png, float(sr[-1]))


# ------------------------------------------------------------------------------------ the map policy (issue 15)
@dataclass(frozen=True)
class CurriculumStage:
    """From ``at_step`` (total env steps over all envs) on, episodes are drawn with these family weights."""

    at_step: int
    weights: dict[str, float]


def parse_stages(raw: Sequence[Mapping[str, Any]]) -> tuple[CurriculumStage, ...]:
    """YAML ``curriculum_stages`` (``[{at_step: 0, weights: {tb3: 1}}, ...]``) -> stages; the first starts at
    step 0 and the steps strictly increase (ValueError naming the bad entry otherwise)."""
    stages: list[CurriculumStage] = []
    for i, item in enumerate(raw):
        if not isinstance(item, Mapping) or set(item) != {"at_step", "weights"}:
            raise ValueError(f"curriculum stage {i} must be a mapping with at_step and weights, got {item!r}")
        at, w = item["at_step"], item["weights"]
        if isinstance(at, bool) or not isinstance(at, int) or at < 0:
            raise ValueError(f"curriculum stage {i}: at_step must be an integer >= 0, got {at!r}")
        if not isinstance(w, Mapping) or not w or any(not (math.isfinite(float(v)) and v >= 0) for v in w.values()):
            raise ValueError(f"curriculum stage {i}: weights must map families to finite values >= 0, got {w!r}")
        if sum(float(v) for v in w.values()) <= 0:
            raise ValueError(f"curriculum stage {i}: weights must have a positive sum, got {w!r}")
        stages.append(CurriculumStage(int(at), {str(k): float(v) for k, v in w.items()}))
    if not stages or stages[0].at_step != 0:
        raise ValueError(f"the first curriculum stage must start at step 0, got {list(raw)!r}")
    steps = [st.at_step for st in stages]
    if any(b <= a for a, b in itertools.pairwise(steps)):
        raise ValueError(f"curriculum stage steps must strictly increase, got {steps}")
    return tuple(stages)


def stage_index(stages: Sequence[CurriculumStage], step: int) -> int:
    """The stage in force at total env step ``step``: the last one with ``at_step <= step``."""
    return max(i for i, st in enumerate(stages) if st.at_step <= step)


class _CurriculumCallback(BaseCallback):
    """Switches the envs' ScenarioCurriculum to the stage of ``num_timesteps`` (logged), keeps one row per
    finished episode (step, stage, family, return, length, success) and stops at the wall-clock deadline."""

    def __init__(
        self,
        stages: Sequence[CurriculumStage],
        deadline: float | None = None,
        checkpoint_dir: Path | None = None,
        checkpoint_every: int = 20_000,
    ) -> None:
        super().__init__()
        self.stages = tuple(stages)
        self.deadline = deadline
        self.checkpoint_dir, self.checkpoint_every = checkpoint_dir, int(checkpoint_every)
        self._next_checkpoint = int(checkpoint_every)
        self.stage = -1
        self.rows: list[dict[str, Any]] = []
        self.switches: list[tuple[int, int]] = []  # (step, stage)
        self.stopped_by_deadline = False

    def _apply(self) -> None:
        k = stage_index(self.stages, self.num_timesteps)
        if k != self.stage:
            self.training_env.env_method("set_weights", self.stages[k].weights)
            self.stage = k
            self.switches.append((self.num_timesteps, k))
            log.info("curriculum stage %d at step %d: weights %s", k, self.num_timesteps, self.stages[k].weights)

    def _on_training_start(self) -> None:
        every = self.checkpoint_every  # the next multiple of it (a resumed run starts past zero)
        self._next_checkpoint = (self.num_timesteps // every + 1) * every
        self._apply()

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            ep = info.get("curriculum_episode")
            if ep is not None:
                self.rows.append({"step": self.num_timesteps, "stage": self.stage, **ep})
        self._apply()  # takes effect from each env's next reset
        if self.checkpoint_dir is not None and self.num_timesteps >= self._next_checkpoint:
            self._next_checkpoint += self.checkpoint_every
            self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
            self.model.save(self.checkpoint_dir / "model.zip")
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(str(self.checkpoint_dir / "vecnormalize.pkl"))
            write_curve_csv(self.rows, self.checkpoint_dir / "curve.csv")
            log.info("checkpoint at step %d (%d episodes)", self.num_timesteps, len(self.rows))
        if self.deadline is not None and time.time() >= self.deadline:
            self.stopped_by_deadline = True
            log.info("wall-clock deadline reached at step %d: stopping", self.num_timesteps)
            return False
        return True


CURVE_FIELDS = ("step", "stage", "family", "key", "return", "length", "is_success")


def write_curve_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def episode_curve_png(
    rows: Sequence[Mapping[str, Any]], switches: Sequence[int], out_png: Path, window: int = 50
) -> Path:
    """Training-episode success rate and return (moving mean over ``window`` episodes of each family) against
    env steps, with the curriculum's stage switches as vertical lines. Agg canvas, object API."""
    fig = _agg_figure((8, 5))
    ax, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    for fam in sorted({str(r["family"]) for r in rows}):
        sel = [r for r in rows if r["family"] == fam]
        steps = np.array([r["step"] for r in sel], dtype=float)
        k = np.ones(min(window, len(sel))) / min(window, len(sel))
        for a, key in ((ax, "is_success"), (ax2, "return")):
            v = np.array([float(r[key]) for r in sel])
            a.plot(steps[len(k) - 1 :], np.convolve(v, k, mode="valid"), label=f"{fam} ({len(sel)} episodes)")
    for a in (ax, ax2):
        for s in switches:
            a.axvline(s, color="grey", ls=":", lw=1)
        a.grid(alpha=0.3)
    ax.set_ylabel(f"success (mean of {window})")
    ax.set_ylim(-0.02, 1.02)
    if rows:
        ax.legend(loc="upper left", fontsize=8)
    ax2.set_ylabel("episode return")
    ax2.set_xlabel("environment steps (dotted: curriculum stage switch)")
    ax.set_title("map policy (PPO + CNN): training episodes")
    return _save_png(fig, out_png, dpi=110)


@dataclass(frozen=True)
class MapTrainSummary:
    model_path: Path
    curve_csv: Path
    curve_png: Path
    timesteps: int  # env steps actually done (less than asked when the deadline stopped the run)
    steps_per_s: float
    episodes: int


def train_map_policy(
    env_id: str = "EKFNavFast-v0",
    *,
    timesteps: int = 100_000,
    n_envs: int = 2,
    seed: int = 0,
    out: str | Path = "runs/ppo_map",
    hyperparams: str | Path | None = None,
    train_seeds: tuple[int, int] | None = None,
    subproc: bool = False,
    time_limit_s: float | None = None,
    progress: bool = False,
    resume: str | Path | None = None,
) -> MapTrainSummary:
    """PPO with the map features extractor (``ppo_map.yml``) under the YAML's ``curriculum_stages`` over the
    suite's training seeds (``train_seeds``: a range inside every family's training seeds; the held-out
    [9000, 10000) is refused). Writes model.zip, vecnormalize.pkl, meta.json (the config), curve.csv and
    learning_curve.png to ``out``; ``time_limit_s`` stops the run early (the model is saved either way).
    ``resume``: a ``checkpoint`` folder of an earlier run (model.zip, vecnormalize.pkl, curve.csv) to continue
    from, at its step count (so the schedule goes on where it was); ``timesteps`` is then the new total."""
    from stable_baselines3.common.vec_env import VecNormalize

    from navgym.agents.map_policy import PPO_MAP_YAML, _curriculum_kwargs, build_map_ppo, check_train_seeds
    from navgym.agents.sb3 import load_hyperparams
    from navgym.scenarios import get_scenario

    if timesteps < 1 or n_envs < 1:
        raise ValueError(f"timesteps and n_envs must be >= 1, got {timesteps} and {n_envs}")
    if time_limit_s is not None and not (math.isfinite(time_limit_s) and time_limit_s > 0):
        raise ValueError(f"time_limit_s must be finite and > 0, got {time_limit_s}")
    yml = Path(hyperparams) if hyperparams else PPO_MAP_YAML
    hp = load_hyperparams("ppo", env_id, yml)
    stages = parse_stages(hp.get("curriculum_stages") or [{"at_step": 0, "weights": {"tb3": 1.0}}])
    families = sorted({f for st in stages for f in st.weights})
    if train_seeds is not None:
        train_seeds = check_train_seeds(train_seeds, [get_scenario(f) for f in families])
    over: dict[str, Any] = {"families": families, "base": families[0], "weights": stages[0].weights}
    if train_seeds is not None:
        over["seeds"] = train_seeds
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    model, venv = build_map_ppo(env_id, n_envs=n_envs, seed=seed, hyperparams=yml, subproc=subproc, curriculum=over)
    rows: list[dict[str, Any]] = []
    if resume is not None:
        model, venv, rows = _resume(Path(resume), venv, seed)
    start_steps = int(model.num_timesteps)
    if start_steps >= timesteps:
        venv.close()
        raise ValueError(f"the resumed run has {start_steps} steps already; timesteps must exceed it, got {timesteps}")
    deadline = None if time_limit_s is None else time.time() + time_limit_s
    cb = _CurriculumCallback(stages, deadline, checkpoint_dir=outp / "checkpoint")
    cb.rows = rows
    t0 = time.perf_counter()
    try:
        model.learn(
            total_timesteps=int(timesteps) - start_steps,
            callback=cb,
            progress_bar=progress,
            reset_num_timesteps=resume is None,
        )
        wall = time.perf_counter() - t0
        model.save(outp / "model.zip")
        if isinstance(venv, VecNormalize):
            venv.save(str(outp / "vecnormalize.pkl"))
    finally:
        venv.close()
    done = int(model.num_timesteps)
    csv_path = write_curve_csv(cb.rows, outp / "curve.csv")
    switch_steps = [st.at_step for st in stages[1:] if st.at_step <= done]  # a resumed run missed the earlier ones
    png = episode_curve_png(cb.rows, switch_steps, outp / "learning_curve.png")
    meta = {
        "env_id": env_id,
        "algo": "ppo",
        "policy": "map",
        "seed": seed,
        "timesteps_requested": int(timesteps),
        "timesteps": done,
        "stopped_by_deadline": cb.stopped_by_deadline,
        "wall_s": round(wall, 1),
        "steps_per_s": round((done - start_steps) / wall, 2),
        "resumed_from": None if resume is None else {"path": str(resume), "step": start_steps},
        "n_envs": n_envs,
        "subproc": subproc,
        "train_seeds": list(train_seeds) if train_seeds else None,
        "curriculum_stages": [{"at_step": st.at_step, "weights": st.weights} for st in stages],
        "stage_switches": [{"step": s, "stage": k} for s, k in cb.switches],
        "hyperparams": yaml.safe_load(yml.read_text(encoding="utf-8"))[env_id],
        "wrapper": {"n_sectors": _curriculum_kwargs(hp)[0]},
        "env_kwargs": dict(hp.get("env_kwargs") or {}),
    }
    (outp / "meta.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
    return MapTrainSummary(outp / "model.zip", csv_path, png, done, (done - start_steps) / wall, len(cb.rows))


def _resume(ckpt: Path, venv: Any, seed: int) -> tuple[Any, Any, list[dict[str, Any]]]:
    """The checkpoint's PPO and VecNormalize statistics on the freshly built envs, and its episode rows."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    missing = [n for n in ("model.zip", "vecnormalize.pkl", "curve.csv") if not (ckpt / n).exists()]
    if missing:
        venv.close()
        raise FileNotFoundError(f"resume folder {ckpt} lacks {missing}")
    inner = venv.venv if isinstance(venv, VecNormalize) else venv
    vn = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), inner)
    model = PPO.load(ckpt / "model.zip", env=vn, device="cpu", seed=seed)
    with open(ckpt / "curve.csv", encoding="utf-8") as f:
        rows: list[dict[str, Any]] = [
            {
                **r,
                "step": int(r["step"]),
                "stage": int(r["stage"]),
                "return": float(r["return"]),
                "length": int(r["length"]),
                "is_success": r["is_success"] == "True",
            }
            for r in csv.DictReader(f)
        ]
    log.info("resumed from %s at step %d (%d episodes)", ckpt, model.num_timesteps, len(rows))
    return model, vn, rows
