"""MuJoCo planar-pushing simulator: ``PushEnv`` with table and wrist cameras, the paper's oracles,
goal predicates, prompt samplers and scene samplers.

Conventions (DESIGN.md): world = robot base frame, z up, table top at z = 0; SI units inside
(m, rad, s); pixels only in prompts and images. Pixel coordinates are continuous, x right, y down,
(0, 0) is the top-left corner of the top-left pixel, so pixel (col, row) covers
[col, col + 1) x [row, row + 1): resizing an image is then a pure scale, as in
``upp.prompt.Prompt.resized``. Object yaw ``theta`` is the heading of the object's long (local x)
axis, wrapped to (-pi, pi]; a cuboid is symmetric modulo pi.

End-effector frame: the EE point lies midway between the two fingertips, ``ee_height_m`` above
the table. At yaw 0 the EE axes equal the world axes (x forward, away from the base; y along the
finger opening; z up, the tool pointing down along -z); a yaw ``psi`` is the quaternion
``[cos(psi/2), 0, 0, sin(psi/2)]`` (w first). The wrist camera sits on the +x side of the gripper.

Public API
----------
Configuration (``upp.sim.config``; built by Hydra from ``conf/env/*.yaml`` via ``_target_``)::

    EnvConfig(image_width_px=320, image_height_px=240, table_camera=CameraConfig(...),
              wrist_camera=CameraConfig(...), gripper=GripperConfig(), thresholds=GoalThresholds(),
              render=RenderConfig(), workspace_x_m=(0.15, 0.45), workspace_y_m=(-0.30, 0.30),
              ee_height_m=0.008, max_step_m=0.02, max_yaw_step_rad=0.2, physics_dt_s=0.002,
              control_hz=10.0, time_limit_s=30.0, terminate_on_success=True,
              scene="train/mixed", prompt=PromptSamplerConfig())
    CameraConfig(ref_width_px, ref_height_px, fx_px, fy_px, cx_px, cy_px,   # intrinsics at ref size
                 pos_m, lookat_m, up, attach)            # attach: "world" (table) or "ee" (wrist)
    GripperConfig(finger_gap_m, finger_width_m, finger_thickness_m, finger_length_m, ...)
    GoalThresholds(displacement_eps_m=0.03, grouping_eps_m=0.05, grouping_delta_rad=0.2618,
                   singulation_r_m=0.10, tipped_tilt_rad=0.35, lifted_m=0.01, table_margin_m=0.0)
    RenderConfig(shadows=False, antialias=False)
    PromptSamplerConfig(kind="human" | "vlm", noise_px=2.0, singulation_length_m=0.10)

Scene description (``upp.sim.spec``)::

    ObjectSpec(x_m, y_m, theta_rad, size_m=(0.12, 0.03, 0.03), mass_kg=0.08, friction=0.5, rgba=...)
    TaskSpec(task, source_index, target_index=None, goal_xy_m=None, direction_xy=None)
        displacement: goal_xy_m (2,) table point; grouping: target_index;
        singulation: direction_xy (2,) unit push direction in the world plane.
    SceneSpec(objects: tuple[ObjectSpec, ...], task: TaskSpec, ee_start_xy_m=(0.2, 0.0),
              ee_start_yaw_rad=0.0, seed=None, setting="")

Environment (``upp.sim.env``)::

    env = PushEnv(config: EnvConfig | None = None, render_mode: "rgb_array" | None = None)
    obs, info = env.reset(seed=None, options=None)
        options (all optional): "scene": SceneSpec (else sampled from config.scene with the seed),
        "prompt": upp.prompt.Prompt (else sampled by config.prompt from the scene's TaskSpec),
        "prompt_kind": "human" | "vlm" (overrides config.prompt.kind for this episode).
        The episode's goal is resolved from the prompt with the oracles on I0 (paper, Sec. III-B):
        source = Obj(I0, u1); displacement goal = Pos(I0, u2); grouping target = Obj(I0, u2);
        singulation direction = unit(Pos(I0, u2) - Pos(I0, u1)). A prompt whose u1 (or grouping
        u2) hits no object raises ValueError.
    obs, reward, terminated, truncated, info = env.step(action)   # one 10 Hz control tick
    state, reward, terminated, truncated, info = env.step_state(action)  # same physics, no render
    obs = env.observe()                                        # render the current observation

    action: (7,) [x, y, z, qw, qx, qy, qz] absolute EE pose target (m, unit quaternion w first).
        The env projects it onto the planar constraint (z := ee_height_m, yaw-only rotation),
        clips (x, y) to the workspace, then limits the change from the previous target to
        max_step_m and max_yaw_step_rad; the target is interpolated over the 50 physics steps.
    obs: {keys.IMAGE_TABLE: (H, W, 3) uint8, keys.IMAGE_WRIST: (H, W, 3) uint8,
          keys.STATE: (7,) float32 measured EE pose}
    reward: 1.0 on the tick the goal predicate holds, else 0.0 (success is the metric, not reward).
    terminated: success (if terminate_on_success) or failure (an object tipped / left the table).
    truncated: the time limit (time_limit_s * control_hz ticks) was reached.
    info keys (reset and step):
        "object_poses"   (N, 3) float64 [x_m, y_m, theta_rad]
        "tipped"         (N,) bool     long axis tilted > tipped_tilt_rad, or lifted > lifted_m
        "off_table"      (N,) bool     centre outside the table top
        "prompt"         upp.prompt.Prompt   (pixels on the table image, image_size = (W, H))
        "task"           TaskSpec, the goal resolved from the prompt
        "success"        bool          goal predicate holds and no failure
        "failure"        str           "" or "tipped" / "off_table"
        "errors"         dict[str, float], task-specific continuous errors (see predicates)
        "tick"           int           control ticks since reset
        step only:
        "action_applied" (7,) float64  the pose target actually commanded after projection/clipping
        "action_changed" dict[str, bool] keys "height", "tilt", "workspace", "step", "yaw_step",
                         "quaternion_norm": which projections changed the command (tolerances
                         1e-4 m, 1e-3 rad)
    Accessors: env.scene, env.task, env.prompt, env.initial_table_image (I0, (H, W, 3) uint8),
    env.initial_segmentation ((H, W) int16 object index, -1 = background), env.table_camera
    (PinholeCamera), env.object_poses() -> (N, 3), env.ee_pose() -> (7,), env.ee_target() -> (7,),
    env.fingertip_positions() -> (2, 3) world (left, right), env.object_flags() -> (tipped, off_table),
    env.obj(u) -> int | None, env.pos(u) -> (2,), env.evaluate() -> GoalResult.

Oracles and projection (``upp.sim.camera``, ``upp.sim.oracles``)::

    PinholeCamera(fx_px, fy_px, cx_px, cy_px, width_px, height_px, rot_cam_to_world (3, 3), pos_m (3,))
        .project(points_w (..., 3)) -> (..., 2) px       .ray(pixels (..., 2)) -> (origins, dirs)
        .pixel_to_table(pixels (..., 2), z_m=0.0) -> (..., 2) world xy
    obj_oracle(segmentation (H, W) int, u) -> int | None     # Obj(I0, u)
    pos_oracle(camera, u) -> (2,) world xy                    # Pos(I0, u)

Goal predicates (``upp.sim.predicates``)::

    evaluate_goal(task: TaskSpec, poses (N, 3), tipped (N,), off_table (N,), thresholds) -> GoalResult
    GoalResult(success: bool, failure: str, errors: dict[str, float])
        displacement errors: "distance_m"   |p_src - goal|                  success: < eps
        grouping errors:     "pair_distance_m", "angle_diff_rad" (mod pi, in [0, pi/2])
                             success: distance < grouping_eps_m and angle < grouping_delta_rad
        singulation errors:  "clearance_m" = min_j |p_src - p_j| (inf alone), "min_gap_m"
                             (footprint-to-footprint) success: clearance > singulation_r_m
    yaw_diff_mod_pi(a_rad, b_rad) -> float in [0, pi/2]

Samplers (``upp.sim.scenes``, ``upp.sim.prompts``)::

    scene_sampler(name: str, split="train" | "eval") -> SceneSampler   # presets, see SCENE_PRESETS
    SceneSampler(...).sample(seed: int) -> SceneSpec                    # deterministic in seed
    SCENE_PRESETS: train/{displacement,grouping,singulation,mixed}, table1/{...,mixed},
        table2/{displacement_3,displacement_5,grouping_3,grouping_5,singulation_2clusters,mixed},
        unseen/{displacement,grouping,singulation,mixed}
    Train and eval scenes come from disjoint seed streams: the split name is part of the
    SeedSequence entropy, so split "eval" never reproduces a "train" scene for any seed.
    PromptSampler(config).sample(task, segmentation, camera, rng) -> Prompt

Rendering: the GL backend comes from ``MUJOCO_GL`` (``egl`` works on CPU here). Shadows and
multisampling are off by default (about 4x faster) and on with ``RenderConfig``.
"""

from upp.sim.camera import Intrinsics, PinholeCamera
from upp.sim.config import (
    CameraConfig,
    EnvConfig,
    GoalThresholds,
    GripperConfig,
    PromptSamplerConfig,
    RenderConfig,
)
from upp.sim.env import ENV_VERSION, PushEnv
from upp.sim.geometry import wrap_angle, yaw_diff_mod_pi, yaw_quat
from upp.sim.oracles import obj_oracle, pos_oracle
from upp.sim.predicates import ERROR_KEYS, GoalResult, ObjectState, evaluate_goal
from upp.sim.prompts import PromptSampler, resolve_prompt
from upp.sim.scenes import (
    MIXTURES,
    SCENE_PRESETS,
    MixtureSampler,
    ObjectDistribution,
    SceneSampler,
    SceneSetting,
    preset_names,
    scene_sampler,
)
from upp.sim.spec import BLOCK_SIZE_M, UNSEEN_BLOCK_SIZE_M, ObjectSpec, SceneSpec, TaskSpec

__all__ = [
    "BLOCK_SIZE_M",
    "ENV_VERSION",
    "ERROR_KEYS",
    "MIXTURES",
    "SCENE_PRESETS",
    "UNSEEN_BLOCK_SIZE_M",
    "CameraConfig",
    "EnvConfig",
    "GoalResult",
    "GoalThresholds",
    "GripperConfig",
    "Intrinsics",
    "MixtureSampler",
    "ObjectDistribution",
    "ObjectSpec",
    "ObjectState",
    "PinholeCamera",
    "PromptSampler",
    "PromptSamplerConfig",
    "PushEnv",
    "RenderConfig",
    "SceneSampler",
    "SceneSetting",
    "SceneSpec",
    "TaskSpec",
    "evaluate_goal",
    "obj_oracle",
    "pos_oracle",
    "preset_names",
    "resolve_prompt",
    "scene_sampler",
    "wrap_angle",
    "yaw_diff_mod_pi",
    "yaw_quat",
]
