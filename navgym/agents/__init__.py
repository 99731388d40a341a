"""Agents that act on the navgym envs: the planner-following agent (the SB3 baseline lives beside it)."""

from navgym.agents.planner_agent import PlannerAgent, PlannerAgentConfig, PlanRecord

__all__ = ["PlanRecord", "PlannerAgent", "PlannerAgentConfig"]
