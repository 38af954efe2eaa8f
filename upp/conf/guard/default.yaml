# The motion guard between every policy and every consumer (upp.runtime.guard): a rejected or
# clipped command is counted in the eval JSON / deploy log. Safety bounds, looser than the
# simulator's tracking limits (2 cm, 0.2 rad per tick): in normal operation it changes nothing.
_target_: upp.runtime.guard.GuardConfig
workspace_x_m: [0.15, 0.45]
workspace_y_m: [-0.30, 0.30]
z_m: [0.005, 0.08]
max_step_m: 0.05
max_yaw_step_rad: 0.5
