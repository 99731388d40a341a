"""The outputs of ``navgym compare --suite``: one markdown table per family with the paired tests against the
reference agent, ``episodes.csv`` (one row per agent and episode), ``suite.json`` (the tables and tests as
data) and one ``suite_<family>.png`` per family. :func:`run_suite_compare` checks everything, runs the
episodes (:mod:`navgym.eval.suite_compare`) and writes them.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from navgym.eval.compare import BINARY_METRICS, CSV_COLUMNS, METRICS, record_value
from navgym.eval.episode import EpisodeRecord, env_id_for
from navgym.eval.suite_agents import resolve_agents, suite_agent_name
from navgym.eval.suite_compare import (
    ALPHA,
    DEFAULT_REFERENCE,
    FamilyResult,
    RefusedEpisode,
    family_of,
    family_results,
    run_suite_episodes,
    suite_specs,
)
from navgym.scenarios import get_scenario

__all__ = ["family_table", "run_suite_compare", "write_suite_outputs"]

HEADERS = {
    "success": "success",
    "collision": "collision",
    "timeout": "timeout",
    "spl": "SPL",
    "sct": "SCT",
    "path_length_m": "path [m]",
    "time_s": "time [s]",
    "min_clearance_m": "min clear. [m]",
    "ate_m": "ATE [m]",
}
SUITE_CSV_COLUMNS = ("family", *CSV_COLUMNS)
LEGEND = (
    "Rates: share of episodes with the 95 % Wilson interval [low, high]; SPL, SCT, min clearance and ATE "
    "(unaligned RMSE of the SLAM pose) as mean ± the 95 % Student-t half-width over all episodes, path length "
    "and time over successful episodes. SPL: Anderson et al. 2018; SCT: success weighted by completion time, "
    "S * t / max(T, t) with t = shortest path / top speed (Yokoyama et al. 2021). Paired tests against the "
    "reference agent on the same episodes: Δ success with the exact McNemar p-value (A-only/ref-only "
    "discordant episodes), Δ SPL with the paired-bootstrap 95 % interval; `*` marks a difference significant "
    f"at {ALPHA:.0%} (McNemar p < {ALPHA}; SPL interval excluding 0). p-values are per pair, uncorrected."
)


def _cell(key: str, v: tuple[float, float, float]) -> str:
    m, lo, hi = v
    if not math.isfinite(m):
        return "n/a"
    if key in BINARY_METRICS:
        return f"{m:.2f} [{lo:.2f}, {hi:.2f}]"
    if not math.isfinite(lo):
        return f"{m:.3f}"
    return f"{m:.3f} ± {(hi - lo) / 2:.3f}"


def family_table(fr: FamilyResult) -> str:
    """The markdown table of one family: every metric, then each agent's paired tests vs the reference."""
    ref = fr.reference
    cols = [HEADERS[k] for k in METRICS] + [f"Δ success vs {ref} (p)", f"Δ SPL vs {ref} [95 % CI]"]
    out = "| agent | n | " + " | ".join(cols) + " |\n|---|---|" + "---|" * len(cols) + "\n"
    for row in fr.rows:
        a = row["agent"]
        cells = [_cell(k, row[k]) for k in METRICS]
        pair = fr.pairs.get(a)
        if pair is None:
            cells += ["(reference)", "(reference)"]
        else:
            d_succ = pair.success_a[0] - pair.success_b[0]
            mc, b = pair.mcnemar, pair.spl
            mark_s = " *" if fr.success_significant(a) else ""
            mark_p = " *" if fr.spl_significant(a) else ""
            cells.append(f"{d_succ:+.2f} (p={mc.p_value:.3f}; {mc.a_only}/{mc.b_only}){mark_s}")
            spl = "n/a" if not math.isfinite(b.mean_diff) else f"{b.mean_diff:+.3f} [{b.low:+.3f}, {b.high:+.3f}]"
            cells.append(spl + mark_p)
        out += f"| {a} | {row['episodes']} | " + " | ".join(cells) + " |\n"
    return out


def _finite(v: Any) -> Any:
    """JSON has no NaN: non-finite floats become null (recursively through lists, tuples and dicts)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


def _family_json(fr: FamilyResult) -> dict[str, Any]:
    pairs = []
    for a, p in fr.pairs.items():
        pairs.append(
            {
                **p.row(),
                "success_significant": fr.success_significant(a),
                "spl_significant": fr.spl_significant(a),
            }
        )
    return {"family": fr.family, "reference": fr.reference, "rows": fr.rows, "pairs": pairs}


def write_suite_outputs(
    records: Sequence[EpisodeRecord],
    out: Path,
    results: Sequence[FamilyResult],
    *,
    header: str = "",
    meta: dict[str, Any] | None = None,
    refused: Sequence[RefusedEpisode] = (),
) -> dict[str, Path]:
    """``episodes.csv``, ``suite.md`` (``header``, the legend, one table per family, the episodes the env
    refused), ``suite.json`` (``meta`` plus the tables, tests and refusals) and ``suite_<family>.png`` into
    ``out``; returns the paths by name."""
    from navgym.eval.plots import plot_agent_comparison

    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {"csv": out / "episodes.csv", "md": out / "suite.md", "json": out / "suite.json"}
    with open(paths["csv"], "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=SUITE_CSV_COLUMNS)
        w.writeheader()
        for r in records:
            w.writerow({"family": family_of(r)} | {c: record_value(r, c) for c in CSV_COLUMNS})
    md = header + LEGEND + "\n"
    for fr in results:
        md += f"\n### {fr.family}\n\n" + family_table(fr)
        png = out / f"suite_{fr.family}.png"
        marks = {a: (fr.success_significant(a), fr.spl_significant(a)) for a in fr.pairs}
        plot_agent_comparison(png, fr.rows, marks, title=f"{fr.family}: agents on the same held-out episodes")
        paths[f"png_{fr.family}"] = png
    reasons = {r.world: r.reason for r in refused}  # one line per episode (every agent was refused alike)
    if reasons:
        md += "\nEpisodes the env refused at reset, left out for every agent:\n\n"
        md += "".join(f"- {k}: {v}\n" for k, v in reasons.items())
    paths["md"].write_text(md, encoding="utf-8")
    doc = {**(meta or {}), "alpha": ALPHA, "families": [_family_json(fr) for fr in results]}
    doc["refused"] = [{"episode": k, "reason": v} for k, v in reasons.items()]
    paths["json"].write_text(json.dumps(_finite(doc), indent=1, allow_nan=False), encoding="utf-8")
    return paths


def run_suite_compare(
    out: str | Path,
    agents: Sequence[str],
    *,
    families: Sequence[str] | None = None,
    per_family: int = 10,
    first: int = 0,
    reference: str = DEFAULT_REFERENCE,
    backend: str = "kinematic",
    workers: int = 2,
    ray_address: str | None = None,
    progress: bool = True,
    model_dir: str | Path | None = None,
) -> str:
    """``navgym compare --suite``: every agent spec on ``per_family`` held-out episodes of each family (seeds
    from the family's held-out start + ``first``); writes the outputs of :func:`write_suite_outputs` into
    ``out`` and returns ``suite.md``'s text. Agents (``ppo-map`` resolved to ``model_dir`` or the default
    model, or skipped with a line in the header: :func:`navgym.eval.suite_agents.resolve_agents`), the
    reference (one of the agents that run), families, counts, the backend and ``out`` are checked before any
    episode runs."""
    from navgym.eval.outputs import writable_dir

    if not agents:
        raise ValueError("agents is empty: name at least one agent")
    if len(set(agents)) != len(agents):
        raise ValueError(f"agent listed twice in {list(agents)}")
    resolved = resolve_agents(agents, model_dir)
    names = [suite_agent_name(a) for a in resolved.specs]
    if reference not in names:
        raise ValueError(f"reference agent {reference!r} is not among the agents that run {names}")
    env_id_for(backend)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    specs = suite_specs(families, per_family, first)
    out_dir = writable_dir(out)
    t0 = time.perf_counter()
    records, refused = run_suite_episodes(
        specs, resolved.specs, backend=backend, workers=workers, ray_address=ray_address, progress=progress
    )
    wall_s = time.perf_counter() - t0
    results = family_results(records, reference)
    fams = list(dict.fromkeys(s.family for s in specs))
    where = f"Ray ({ray_address})" if ray_address is not None else f"{workers} worker process(es)"
    header = (
        f"{len(specs)} held-out episodes ({per_family} per family: {', '.join(fams)}) x {len(names)} agents "
        f"on the {backend} backend, {where}: {wall_s / 60:.1f} min wall time.\n\n"
    )
    given = [f for f in fams if get_scenario(f).map_given]
    header += (
        f"Map given in advance (planner agents plan on the world's static map from the first step): "
        f"{', '.join(given) or 'none'}; explored: {', '.join(f for f in fams if f not in given) or 'none'}."
    )
    if resolved.models:
        header += " Learned agents (local map only): " + ", ".join(f"{a} = {d}" for a, d in resolved.models.items())
        header += "."
    header += "\n\n" + "".join(f"{line}.\n\n" for line in resolved.skipped)
    meta = {
        "agents": names,
        "skipped": resolved.skipped,
        "models": resolved.models,
        "map_given": {f: get_scenario(f).map_given for f in fams},
        "families": fams,
        "per_family": per_family,
        "first": first,
        "backend": backend,
        "workers": workers,
        "ray_address": ray_address,
        "wall_time_s": wall_s,
    }
    write_suite_outputs(records, out_dir, results, header=header, meta=meta, refused=refused)
    return (out_dir / "suite.md").read_text(encoding="utf-8")
