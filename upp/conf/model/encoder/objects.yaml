# Object poses projected into the table-camera image so that they share the prompt's frame
# (upp.models.object_encoder). The calibration is the env's table camera.
_target_: upp.models.object_encoder.ObjectTokenEncoder
camera: ${env.table_camera}
workspace_x_m: ${env.workspace_x_m}
workspace_y_m: ${env.workspace_y_m}
point_height_m: 0.03
hidden_dim: 256
# Each object's offset from the EE, / 0.1 m (pushing is local; docs/results.md).
ee_relative_scale_m: 0.1
out_dim: 128
# One token per step from all slots (flat) or one per object (tokens); see upp.models.object_encoder.
layout: flat
# Each object's offset from the prompt points back-projected onto the table (prompt conditioning
# only; the goal-image baseline sets it false).
goal_relative: true
# A singulation prompt's direction is in pixels: step along it in pixels (false: the features of
# checkpoints trained before 2026-12-24, which turn it by the image's aspect ratio).
pixel_direction: true
# Slots in the env's order ("env") or the prompted block first, then the object nearest P2, then the
# rest by distance from P1, ordered at the window's current step ("prompt") or at the episode's first
# frame ("episode"; upp.models.object_encoder). Checkpoints without the key read "env".
slot_order: env
