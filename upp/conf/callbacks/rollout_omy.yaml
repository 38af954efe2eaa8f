# Checkpointing + LR monitor + rollouts of the EMA policy on the simulated OM-Y (the arm env,
# upp.arm.env.ArmPushEnv), logged as rollout_omy/<row>/success_rate, errors, lengths and videos
# (suite: rollout_suite in train.yaml). Both MuJoCo and OM-Y rollouts: callbacks=[rollout,rollout_omy].
#   upp-train experiment=cpu callbacks=rollout_omy callbacks.rollout_omy.every_n_epochs=5
defaults:
  - default
  - /env@rollout_omy.env: arm
  - _self_
rollout_omy:
  _target_: upp.eval.callback.RolloutCallback
  prefix: rollout_omy
  suite: ${rollout_suite}
  every_n_epochs: 10
  at_end: true
  n_envs: 2
  prompt_kind: human
  videos_per_setting: 1
