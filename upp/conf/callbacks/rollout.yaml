# Checkpointing + LR monitor + PushEnv rollouts of the EMA policy (suite: rollout_suite in train.yaml).
defaults:
  - default
rollout:
  _target_: upp.eval.callback.RolloutCallback
  env: ${env}
  suite: ${rollout_suite}
  every_n_epochs: 10
  at_end: true
  n_envs: 2
  prompt_kind: human
  videos_per_setting: 1
