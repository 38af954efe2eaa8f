"""Evaluation: rollouts in PushEnv, suites, metrics with confidence intervals, Lightning callbacks."""
