# The arm env: PushEnv's scenes, cameras and predicates with the simulated OM-Y (upp.arm.env.ArmPushEnv)
# instead of the floating gripper. Every field: upp.arm.config.ArmEnvConfig (env/arm_schema).
#   upp-eval checkpoint=cpu_x3 env=arm
#   upp-eval checkpoint=cpu_x3 env=arm env.arm.kp_nm_per_rad=800
defaults:
  - arm_schema
  - _self_
