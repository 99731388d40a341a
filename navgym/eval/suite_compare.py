"""``navgym compare --suite``: every agent on the same held-out episodes of each scenario family (issue 15).

An episode is (family, held-out seed): :meth:`navgym.scenarios.Scenario.episode` builds its world, start,
goal and settings (step budget, sensing profile -- ``datasheet`` in every family -- and goal tolerance)
from the seed alone, so a worker process or a Ray task rebuilds exactly the episode every other agent ran.
Each record's ``world`` is the episode key ``<family>/v<version>/<seed>``, which pairs agents episode by
episode.

Per family and agent: success / collision / timeout rates with Wilson intervals and the means of SPL, SCT,
path length, time, minimum clearance and SLAM ATE (:func:`navgym.eval.compare.summarize`). Every agent is
tested against a reference agent (``astar`` by default) on the episodes they share: the exact McNemar test
on success and a paired bootstrap interval on SPL (:mod:`navgym.eval.paired_stats`); a difference is marked
significant at 5 % when McNemar's p < 0.05, or when the SPL interval excludes 0. The p-values are per pair
and not corrected for the number of agents compared.

SPL follows Anderson et al. 2018 and SCT ("success weighted by completion time", Yokoyama et al. 2021,
"Success Weighted by Completion Time: A Dynamics-Aware Evaluation Criteria for Embodied Navigation") is
S * t / max(T, t) with t the shortest path over the robot's top speed; both are computed per episode by
:mod:`navgym.eval.episode`.

Map given: in every family whose settings give the map (all but ``unknown``) the planner agents plan on the
world's static occupancy grid fused with their live SLAM map from the first step
(:meth:`navgym.scenarios.Episode.given_map`); in ``unknown`` they explore. The learned ``ppo-map`` agent
(:mod:`navgym.eval.suite_agents`) runs on the same episodes with its local map only.

Crowd episodes pass their ``extras["pedestrians"]`` to the env's reset: the simulator walks them with sim
time, the lidar sees them and touching one is a collision. The minimum clearance is measured to the static
world only (walls, furniture, pillars), not to the people.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from navgym.eval.compare import run_suite, summarize
from navgym.eval.episode import EpisodeRecord, env_id_for, run_episode
from navgym.eval.paired_stats import PairedComparison, compare_pair
from navgym.eval.suite_agents import build_suite_agent, suite_agent_name
from navgym.scenarios import get_scenario, list_scenarios

log = logging.getLogger(__name__)

__all__ = [
    "ALPHA",
    "FamilyResult",
    "RefusedEpisode",
    "SuiteEpisodeSpec",
    "family_of",
    "family_results",
    "run_suite_episodes",
    "run_suite_spec",
    "split_refused",
    "suite_specs",
]

ALPHA = 0.05  # significance level of the paired tests
DEFAULT_REFERENCE = "astar"


@dataclass(frozen=True, slots=True)
class SuiteEpisodeSpec:
    """One held-out episode of a family: everything else is rebuilt from (family, seed)."""

    episode_id: int
    family: str
    seed: int
    max_steps: int | None = None  # None: the family's step budget (a smaller one only for smoke tests)


def suite_specs(families: Sequence[str] | None, per_family: int, first: int = 0) -> list[SuiteEpisodeSpec]:
    """``per_family`` held-out episodes of each family (default: all five), seeds ``test.start + first`` on.

    ValueError for an unknown family (naming the known ones), a repeated family, ``per_family < 1``,
    ``first < 0`` or a request past the held-out range."""
    fams = list(list_scenarios() if families is None else families)
    if not fams:
        raise ValueError(f"families is empty; choose from {list(list_scenarios())}")
    dup = sorted({f for f in fams if fams.count(f) > 1})
    if dup:
        raise ValueError(f"family listed twice: {dup}")
    for name, v in (("per_family", per_family), ("first", first)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{name} must be an integer, got {v!r}")
    if per_family < 1 or first < 0:
        raise ValueError(f"need per_family >= 1 and first >= 0, got per_family={per_family}, first={first}")
    specs: list[SuiteEpisodeSpec] = []
    for fam in fams:
        r = get_scenario(fam).test_seeds  # ValueError naming the known families
        if first + per_family > len(r):
            raise ValueError(
                f"{fam!r} has {len(r)} held-out seeds [{r.start}, {r.stop}); asked for first={first}, n={per_family}"
            )
        n0 = len(specs)
        specs += [SuiteEpisodeSpec(n0 + i, fam, r.start + first + i) for i in range(per_family)]
    return specs


@dataclass(frozen=True, slots=True)
class RefusedEpisode:
    """A generated episode the env refused at reset (e.g. a start closer to a thin table leg than the robot's
    radius: the generator's raster missed the leg). Not run; :func:`split_refused` leaves the episode out
    for every agent, and the report lists it."""

    episode: int
    agent: str
    world: str  # the episode key
    seed: int
    reason: str


def run_suite_spec(
    spec: SuiteEpisodeSpec, agent_spec: str, backend: str = "kinematic"
) -> EpisodeRecord | RefusedEpisode:
    """Run one agent on one suite episode (safe in any process): the episode's world, start, goal, step
    budget, sensing profile, goal tolerance and pedestrians (crowd), on ``backend``'s EKF-SLAM env; a
    planner agent plans on the episode's given map where the family gives one
    (:func:`navgym.eval.suite_agents.build_suite_agent`)."""
    import gymnasium as gym

    import navgym  # noqa: F401

    ep = get_scenario(spec.family).episode(spec.seed, "test")
    st = ep.settings
    agent, env_kwargs = build_suite_agent(agent_spec, ep)  # planners get the family's given map (not unknown)
    env = gym.make(
        env_id_for(backend),
        world=ep.world,
        max_episode_steps=st.max_steps if spec.max_steps is None else spec.max_steps,
        sensing=st.sensing,
        goal_tolerance_m=st.goal_tolerance_m,
        **env_kwargs,
    )
    options: dict[str, Any] = {"start": tuple(float(v) for v in ep.start), "goal": tuple(float(v) for v in ep.goal[:2])}
    if "pedestrians" in ep.extras:  # the crowd: the simulator walks them, the lidar sees them, contact = collision
        options["pedestrians"] = tuple(ep.extras["pedestrians"])
    try:
        try:  # the env's own checks (e.g. the start's clearance from the exact geometry) have the last word
            env.reset(seed=spec.seed, options=options)
        except ValueError as e:
            reason = " ".join(str(e).split())
            log.warning("%s refused by the env, left out: %s", ep.key, reason)
            return RefusedEpisode(spec.episode_id, agent.name, ep.key, spec.seed, reason)
        rec = run_episode(env, agent, seed=spec.seed, options=options, episode=spec.episode_id)  # same reset again
    finally:
        env.close()
    return dataclasses.replace(rec, world=ep.key)


def run_suite_episodes(
    specs: Sequence[SuiteEpisodeSpec],
    agents: Sequence[str],
    *,
    backend: str = "kinematic",
    workers: int = 2,
    ray_address: str | None = None,
    progress: bool = True,
) -> tuple[list[EpisodeRecord], list[RefusedEpisode]]:
    """Every agent on every suite spec (process pool or Ray): the records, sorted by (agent order, episode
    id), of the episodes no agent was refused, and the refusals (:func:`split_refused`)."""
    out = run_suite(
        specs,
        agents,
        backend=backend,
        workers=workers,
        ray_address=ray_address,
        progress=progress,
        runner=run_suite_spec,
    )
    order = {suite_agent_name(a): i for i, a in enumerate(agents)}  # 'ppo-map:<folder>' is named 'ppo-map'
    out = sorted(out, key=lambda r: (order.get(r.agent, len(order)), r.episode))
    return split_refused(out)


def split_refused(
    results: Sequence[EpisodeRecord | RefusedEpisode],
) -> tuple[list[EpisodeRecord], list[RefusedEpisode]]:
    """(records, refusals): an episode refused for any agent is dropped for every agent, so the agents
    keep facing the same episodes."""
    refused = [r for r in results if isinstance(r, RefusedEpisode)]
    drop = {r.world for r in refused}
    return [r for r in results if isinstance(r, EpisodeRecord) and r.world not in drop], refused


def family_of(r: EpisodeRecord) -> str:
    """The family of a suite record (its ``world`` is ``<family>/v<version>/<seed>``)."""
    fam, sep, _ = r.world.partition("/")
    if not sep:
        raise ValueError(f"record world {r.world!r} is not a suite episode key '<family>/v<version>/<seed>'")
    return fam


@dataclass(frozen=True)
class FamilyResult:
    """One family's table: per-agent summary rows and every agent's paired test against the reference."""

    family: str
    reference: str
    rows: list[dict[str, Any]]  # :func:`navgym.eval.compare.summarize` rows, agents in order
    pairs: dict[str, PairedComparison]  # agent -> agent vs reference (the reference itself absent)

    def success_significant(self, agent: str) -> bool:
        """McNemar's exact p < ALPHA for ``agent`` vs the reference."""
        p = self.pairs.get(agent)
        return p is not None and p.mcnemar.p_value < ALPHA

    def spl_significant(self, agent: str) -> bool:
        """The paired bootstrap 95 % interval of SPL(agent) - SPL(reference) excludes 0."""
        p = self.pairs.get(agent)
        return p is not None and p.spl.significant


def _check_same_episodes(records: Sequence[EpisodeRecord], family: str) -> None:
    """Every agent ran the same episodes from the same start to the same goal; ValueError otherwise."""
    seen: dict[str, dict[str, tuple[Any, ...]]] = {}
    for r in records:
        seen.setdefault(r.agent, {})[r.world] = (r.start_xy, r.goal_xy)
    agents = list(seen)
    first = seen[agents[0]]
    for a in agents[1:]:
        if set(seen[a]) != set(first):
            diff = sorted(set(seen[a]) ^ set(first))[:3]
            raise ValueError(f"{family}: agents {agents[0]!r} and {a!r} ran different episodes (e.g. {diff})")
        for k, v in seen[a].items():
            if v != first[k]:
                raise ValueError(f"{family} episode {k}: {a!r} started/aimed at {v}, {agents[0]!r} at {first[k]}")


def family_results(
    records: Sequence[EpisodeRecord],
    reference: str = DEFAULT_REFERENCE,
    *,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> list[FamilyResult]:
    """Per family (in order of appearance): summary rows and paired tests of every agent vs ``reference``.
    ValueError when ``reference`` is not among the agents or agents ran different episodes."""
    out: list[FamilyResult] = []
    for fam in dict.fromkeys(family_of(r) for r in records):
        rs = [r for r in records if family_of(r) == fam]
        agents = list(dict.fromkeys(r.agent for r in rs))
        if reference not in agents:
            raise ValueError(f"reference agent {reference!r} did not run in {fam!r}; agents: {agents}")
        _check_same_episodes(rs, fam)
        key = lambda r: r.world  # noqa: E731 - the episode key pairs the agents
        pairs = {
            a: compare_pair(rs, a, reference, key=key, n_resamples=n_resamples, seed=seed)
            for a in agents
            if a != reference
        }
        out.append(FamilyResult(fam, reference, summarize(rs), pairs))
    return out
