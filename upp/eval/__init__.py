"""Evaluation: rollouts in PushEnv, suites, metrics with confidence intervals, Lightning callbacks."""

__all__ = ["callback", "episodes", "metrics", "records", "rollout", "run"]
