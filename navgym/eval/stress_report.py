"""Tables and targets of the SLAM stress matrix (:mod:`navgym.eval.stress`): per-run CSV, one markdown row
per (backend, sensing, world) cell, and issue 11's targets checked on the runs they apply to."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from navgym.eval.stress import StressRun

__all__ = [
    "CsvSink",
    "TargetCheck",
    "check_targets",
    "markdown_table",
    "read_csv",
    "runs_table",
    "targets_table",
    "write_csv",
]

PILLAR_WORLD = "turtlebot3_world"


def _world_has_pillars(world: str) -> bool:
    return not (world.endswith("-nopillars") or world.endswith("-p0") or world == "office")


def _group(runs: Iterable[StressRun]) -> dict[tuple[str, str, str], list[StressRun]]:
    out: dict[tuple[str, str, str], list[StressRun]] = {}
    for r in runs:
        out.setdefault((r.backend, r.sensing, r.world), []).append(r)
    order = {"ideal": 0, "datasheet": 1, "harsh": 2}
    return dict(sorted(out.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 9), kv[0][2])))


def _mean(rs: Sequence[StressRun], key: str) -> float:
    v = np.array([float(getattr(r, key)) for r in rs], dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def _max(rs: Sequence[StressRun], key: str) -> float:
    v = np.array([float(getattr(r, key)) for r in rs], dtype=np.float64)
    return float(np.nanmax(v)) if np.any(np.isfinite(v)) else float("nan")


def _min(rs: Sequence[StressRun], key: str) -> float:
    v = np.array([float(getattr(r, key)) for r in rs], dtype=np.float64)
    return float(np.nanmin(v)) if np.any(np.isfinite(v)) else float("nan")


def markdown_table(runs: Iterable[StressRun]) -> str:
    """One row per (backend, sensing, world): means over seeds (worst seed where a target is per seed)."""
    head = (
        "| backend | sensing | world | runs | ATE SLAM al. mean / max [m] | ATE SLAM unal. [m] "
        "| ATE odom al. / unal. [m] | odom/SLAM min | NEES/3 | steps in band | NEES in run band "
        "| landmarks conf. / true | dup max "
        "| spur max | IoU occ | collisions | lost steps | re-loc. |"
    )
    rows = [head, "|" + "---|" * 18]
    for (backend, sensing, world), rs in _group(runs).items():
        lm = f"{_mean(rs, 'landmarks'):.1f} / {rs[0].true_landmarks}"
        rows.append(
            f"| {backend} | {sensing} | {world} | {len(rs)} | {_mean(rs, 'ate_slam_m'):.3f} / "
            f"{_max(rs, 'ate_slam_m'):.3f} | {_mean(rs, 'ate_slam_unaligned_m'):.3f} | "
            f"{_mean(rs, 'ate_odom_m'):.3f} / {_mean(rs, 'ate_odom_unaligned_m'):.3f} | "
            f"{_min(rs, 'ate_ratio'):.1f}x | {_mean(rs, 'nees_ratio'):.2f} | {_mean(rs, 'nees_steps_in_band'):.0%} | "
            f"{sum(r.nees_in_band for r in rs)}/{len(rs)} | {lm} | {int(_max(rs, 'duplicates'))} | "
            f"{int(_max(rs, 'spurious'))} | {_mean(rs, 'iou_occupied'):.2f} | "
            f"{sum(r.collided for r in rs)}/{len(rs)} | "
            f"{_mean(rs, 'lost_steps'):.0f} | {sum(r.relocalisations for r in rs)} |"
        )
    return "\n".join(rows)


def runs_table(runs: Iterable[StressRun]) -> str:
    """One row per tour: what a failing cell's seeds did."""
    rows = [
        "| backend | sensing | world | seed | steps | ATE SLAM al. / unal. [m] | ATE odom al. [m] | NEES/3 (tau) "
        "| conf. / dup / spur | IoU occ | ended | lost steps (events) | re-loc. | scan-match updates |",
        "|" + "---|" * 14,
    ]
    for (_, _, _), rs in _group(runs).items():
        for r in sorted(rs, key=lambda r: r.seed):
            rows.append(
                f"| {r.backend} | {r.sensing} | {r.world} | {r.seed} | {r.steps} | {r.ate_slam_m:.3f} / "
                f"{r.ate_slam_unaligned_m:.3f} | {r.ate_odom_m:.3f} | {r.nees_ratio:.2f} ({r.nees_tau:.0f}) | "
                f"{r.landmarks} / {r.duplicates} / {r.spurious} | {r.iou_occupied:.2f} | {r.ended} | "
                f"{r.lost_steps} ({r.lost_events}) | {r.relocalisations} | {r.scan_match_updates} |"
            )
    return "\n".join(rows)


@dataclass(frozen=True, slots=True)
class TargetCheck:
    """One target of issue 11 on one (backend, sensing, world) cell: held or not, and what was measured."""

    backend: str
    sensing: str
    world: str
    target: str
    passed: bool
    measured: str


def _checks_for(sensing: str, world: str) -> list[tuple[str, Callable[[Sequence[StressRun]], tuple[bool, str]]]]:
    """The targets that apply to a cell (issue 11, 'Targets')."""

    def ate_le(limit: float) -> tuple[str, Callable[[Sequence[StressRun]], tuple[bool, str]]]:
        return f"ATE aligned <= {limit} m every seed", lambda rs: (
            all(r.ate_slam_m <= limit for r in rs),
            f"max {_max(rs, 'ate_slam_m'):.4f} m",
        )

    def ratio_ge(k: float) -> tuple[str, Callable[[Sequence[StressRun]], tuple[bool, str]]]:
        return f"odom/SLAM ATE >= {k:g}x every seed", lambda rs: (
            all(r.ate_ratio >= k for r in rs),
            f"min {_min(rs, 'ate_ratio'):.1f}x",
        )

    def no_collision() -> tuple[str, Callable[[Sequence[StressRun]], tuple[bool, str]]]:
        return "no collisions", lambda rs: (
            not any(r.collided for r in rs),
            f"{sum(r.collided for r in rs)}/{len(rs)} collided",
        )

    def dup_le(k: int) -> tuple[str, Callable[[Sequence[StressRun]], tuple[bool, str]]]:
        return f"<= {k} duplicate(s) per run", lambda rs: (
            all(r.duplicates <= k for r in rs),
            f"max {int(_max(rs, 'duplicates'))}",
        )

    if sensing == "datasheet" and world == PILLAR_WORLD:
        return [
            ate_le(0.02),
            ratio_ge(10.0),
            dup_le(1),
            (
                "0 spurious per run",
                lambda rs: (all(r.spurious == 0 for r in rs), f"max {int(_max(rs, 'spurious'))}"),
            ),
            (
                "mean NEES within 2x of 3",
                lambda rs: (1.5 <= _mean(rs, "nees_mean") <= 6.0, f"mean {_mean(rs, 'nees_mean'):.2f}"),
            ),
            no_collision(),
        ]
    if sensing == "datasheet" and not _world_has_pillars(world):
        return [ate_le(0.05), ratio_ge(3.0), no_collision()]
    if sensing == "harsh":
        return [ate_le(0.10), no_collision(), dup_le(2)]
    return []


def check_targets(runs: Iterable[StressRun]) -> list[TargetCheck]:
    """Every applicable target on every cell present in ``runs`` (the issue states them for PyBullet;
    they are checked on both backends and labelled with the backend)."""
    out = []
    for (backend, sensing, world), rs in _group(runs).items():
        for name, fn in _checks_for(sensing, world):
            ok, measured = fn(rs)
            out.append(TargetCheck(backend, sensing, world, name, bool(ok), measured))
    return out


def targets_table(checks: Sequence[TargetCheck]) -> str:
    rows = ["| backend | sensing | world | target | result | measured |", "|---|---|---|---|---|---|"]
    rows += [
        f"| {c.backend} | {c.sensing} | {c.world} | {c.target} | {'pass' if c.passed else 'FAIL'} | {c.measured} |"
        for c in checks
    ]
    return "\n".join(rows)


class CsvSink:
    """Writes each run to ``path`` as it arrives (a long matrix keeps what finished if it is stopped)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh = self.path.open("w", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._fh, StressRun.columns())
        self._writer.writeheader()
        self._fh.flush()

    def __call__(self, run: StressRun) -> None:
        self._writer.writerow(run.row())
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> CsvSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_csv(runs: Iterable[StressRun], path: str | Path) -> None:
    with CsvSink(path) as sink:
        for r in runs:
            sink(r)


def _parse(value: str, kind: Any) -> Any:
    if kind is bool or kind == "bool":
        if value not in ("True", "False"):
            raise ValueError(f"expected True or False, got {value!r}")
        return value == "True"
    if kind is int or kind == "int":
        return int(value)
    if kind is float or kind == "float":
        return float(value) if value != "" else math.nan
    return value


def read_csv(path: str | Path) -> list[StressRun]:
    """The runs of a CSV written by :func:`write_csv` / :class:`CsvSink`."""
    types = {f.name: f.type for f in fields(StressRun)}
    optional = {f.name for f in fields(StressRun) if f.default is not MISSING}  # columns added later
    with Path(path).open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        have = set(reader.fieldnames or ())
        missing = sorted(set(types) - have - optional)
        if missing:
            raise ValueError(f"{path}: not a stress-matrix CSV, missing columns {missing}")
        return [StressRun(**{k: _parse(row[k], types[k]) for k in types if k in have}) for row in reader]
