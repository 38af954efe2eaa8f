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

    EnvConfig(image_width_px=320, image_height_px=240, table_camera=CameraConfig(),
              wrist_camera=wrist_camera_config(), gripper=GripperConfig(), thresholds=GoalThresholds(),
              render=RenderConfig(), prompt=PromptSamplerConfig(),
              workspace_x_m=(0.15, 0.45), workspace_y_m=(-0.30, 0.30),
              table_x_m=(-0.05, 0.65), table_y_m=(-0.45, 0.45), ee_height_m=0.008,
              max_step_m=0.02, max_yaw_step_rad=0.2, physics_dt_s=0.002, control_hz=10.0,
              time_limit_s=30.0, time_factor_by_task={"grouping": 2.0},
              terminate_on_success=True, scene="train/mixed", scene_split="train")
        .substeps (50 physics steps a tick)  .max_ticks (300, the default bound)
        .time_limit_for(task) / .max_ticks_for(task) (grouping: 60 s = 600 ticks)  .image_size ((W, H))
    CameraConfig(ref_width_px=640, ref_height_px=480, fx_px, fy_px, cx_px, cy_px,  # intrinsics at ref size
                 pos_m, lookat_m, up, attach="world" | "ee")   # pose in the world or the EE frame
    GripperConfig(finger_gap_m=0.012, finger_width_m=0.022, finger_thickness_m=0.010,
                  finger_length_m=0.060, palm_size_m=(0.06, 0.09, 0.08), mass_kg=0.5, friction=0.3,
                  weld_timeconst_s=0.01, rgba)   .span_m (outer jaw width, 0.032 m)
    GoalThresholds(displacement_eps_m=0.03, grouping_eps_m=0.05, grouping_delta_rad=15 deg,
                   singulation_r_m=0.10, tipped_tilt_rad=20 deg, lifted_m=0.01, table_margin_m=0.0)
    RenderConfig(shadows=False, antialias=False)
    PromptSamplerConfig(kind="human" | "vlm", noise_px=2.0, singulation_length_m=0.10, min_visible_px=12)

Scene description (``upp.sim.spec``)::

    ObjectSpec(x_m, y_m, theta_rad, size_m=(0.12, 0.03, 0.03), mass_kg=0.08, friction=0.5, rgba=red)
        .pose (3,)  .footprint_radius_m
    TaskSpec(task, source_index, target_index=None, goal_xy_m=None, direction_xy=None)
        displacement: goal_xy_m (2,) table point; grouping: target_index;
        singulation: direction_xy (2,) unit push direction in the world plane (normalized on
        construction). Exactly the field of its task is set.
    SceneSpec(objects: tuple[ObjectSpec, ...], task: TaskSpec, ee_start_xy_m=(0.2, 0.0),
              ee_start_yaw_rad=0.0, seed=None, setting="")   .n_objects  .poses() (N, 3)
    All frozen dataclasses (hashable, comparable, picklable).

Environment (``upp.sim.env``)::

    env = PushEnv(config: EnvConfig | None = None, render_mode: "rgb_array" | None = None)
    obs, info = env.reset(seed=None, options=None)
        options (all optional): "scene": SceneSpec (else sampled from config.scene with ``seed``),
        "prompt": upp.prompt.Prompt on the table image (else sampled from the scene's TaskSpec by
        config.prompt, seeded by ``seed``), "prompt_kind": "human" | "vlm" (overrides
        config.prompt.kind). The objects settle for 0.1 s, then I0 is rendered and the episode's
        task is resolved from the prompt with the oracles on I0 (paper, Sec. III-B):
        source = Obj(I0, u1); displacement goal = Pos(I0, u2); grouping target = Obj(I0, u2);
        singulation direction = unit(Pos(I0, u2) - Pos(I0, u1)). A prompt whose u1 (or grouping
        u2) shows no object, whose displacement goal Pos(I0, u2) is off the table top, or whose
        image_size is not (W, H), raises ValueError; so do a seed that is not None or an int >= 0,
        an unknown option and an option of the wrong type. A refused reset ends the last episode.
    obs, reward, terminated, truncated, info = env.step(action)      # one 10 Hz tick, renders
    state, reward, terminated, truncated, info = env.step_state(action)  # same physics, no render;
                                                                     # state = measured EE pose (7,) float32
    obs = env.observe()                # render the current observation (e.g. after step_state)
    frame = env.render()               # render_mode "rgb_array": table | wrist, (H, 2W, 3) uint8

    action: (7,) [x, y, z, qw, qx, qy, qz], an absolute EE pose target (m, quaternion w first,
        any norm > 0). The env projects it onto the planar constraint (z := ee_height_m; the
        rotation := the yaw of the rotated x axis), clips (x, y) to the workspace, then limits the
        change from the previous target to max_step_m (xy) and max_yaw_step_rad; the mocap target
        moves linearly to it over the tick's 50 physics steps. Non-finite or wrong-shape actions
        raise ValueError; stepping a finished episode raises RuntimeError.
    obs: {keys.IMAGE_TABLE: (H, W, 3) uint8, keys.IMAGE_WRIST: (H, W, 3) uint8,
          keys.STATE: (7,) float32 measured EE pose (the gripper body; qw >= 0)}
    reward: 1.0 on a tick where the goal predicate holds, else 0.0 (success is the metric).
    terminated: failure (an object tipped / left the table), or success if terminate_on_success.
    truncated: the episode's time limit (info["max_ticks"] ticks, per task) was reached without termination.
    info keys (reset and step):
        "object_poses"   (N, 3) float64 [x_m, y_m, theta_rad]
        "tipped"         (N,) bool     long axis tilted > tipped_tilt_rad, or lifted > lifted_m
        "off_table"      (N,) bool     centre outside the table top
        "prompt"         upp.prompt.Prompt   (pixels on I0, image_size = (W, H))
        "task"           TaskSpec, the goal resolved from the prompt (success is judged on it)
        "success"        bool          goal predicate holds and no failure
        "failure"        str           "" | "tipped" | "off_table"
        "errors"         dict[str, float], the task's continuous errors (ERROR_KEYS[task])
        "tick"           int           control ticks since reset
        "max_ticks"      int           this episode's time limit in ticks (EnvConfig.max_ticks_for(task))
      step only:
        "action_applied" (7,) float64  the pose target commanded after projection and clipping
        "action_changed" dict[str, bool] with keys "height", "tilt", "workspace", "step",
                         "yaw_step", "quaternion_norm": which projections changed the command
                         (tolerances 1e-4 m, 1e-3 rad, 1e-3 in quaternion norm)
    Accessors (after reset): env.scene (SceneSpec), env.task (resolved TaskSpec), env.prompt,
    env.initial_table_image (I0 (H, W, 3) uint8), env.initial_segmentation ((H, W) int16 object
    index, -1 = none), env.table_camera (PinholeCamera), env.wrist_camera() (PinholeCamera now),
    env.object_state() -> ObjectState, env.object_poses() -> (N, 3), env.object_flags() ->
    (tipped, off_table), env.ee_pose() -> (7,) measured, env.ee_target() -> (7,) commanded,
    env.fingertip_positions() -> (2, 3) world (left = +y finger, right), env.obj(u) -> int | None,
    env.pos(u) -> (2,), env.evaluate() -> GoalResult, env.model / env.data (read-only use).
    ENV_VERSION: bumped whenever the semantics change; registered with gymnasium as ENV_ID
    ("upp/Push-v1"), so ``gymnasium.make(ENV_ID, config=EnvConfig(...))`` works too.

Oracles and projection (``upp.sim.camera``, ``upp.sim.oracles``)::

    PinholeCamera(intrinsics: Intrinsics, rot_cam_to_world (3, 3), pos_m (3,))   # OpenCV axes
        .project(points_w (..., 3)) -> (..., 2) px        .ray(pixels (..., 2)) -> (origins, dirs)
        .pixel_to_table(pixels (..., 2), z_m=0.0) -> (..., 2) world xy     .in_image(pixels) -> bool
        .image_size -> (W, H)
    Intrinsics(fx_px, fy_px, cx_px, cy_px, width_px, height_px); Intrinsics.from_config(cam, W, H)
    world_camera(CameraConfig, W, H) -> PinholeCamera                 # the table camera, no env needed
    obj_oracle(segmentation (H, W) int, u) -> int | None              # Obj(I0, u)
    pos_oracle(camera, u) -> (2,) world xy                            # Pos(I0, u)

Goal predicates (``upp.sim.predicates``)::

    evaluate_goal(task: TaskSpec, state: ObjectState, thresholds: GoalThresholds) -> GoalResult
    ObjectState(poses (N, 3), tipped (N,), off_table (N,), footprints_m (N, 2))
    GoalResult(success: bool, failure: str, errors: dict[str, float])
        displacement errors: "distance_m" = |p_src - goal|            success: < displacement_eps_m
        grouping errors:     "pair_distance_m", "angle_diff_rad" (mod pi, in [0, pi/2])
                             success: < grouping_eps_m and < grouping_delta_rad
        singulation errors:  "clearance_m" = min_j |p_src - p_j| (inf when alone),
                             "min_gap_m" (footprint to footprint)     success: clearance > singulation_r_m
    yaw_diff_mod_pi(a_rad, b_rad) -> float in [0, pi/2]

Samplers (``upp.sim.scenes``, ``upp.sim.prompts``)::

    scene_sampler(name: str, env: EnvConfig | None = None, split="train" | "eval")
        -> SceneSampler | MixtureSampler, both with .sample(seed: int) -> SceneSpec (deterministic)
    preset_names(): train/{displacement,grouping,singulation,mixed} (1-3 / 2-4 objects / a touching
        cluster of 3; mixed weights 200:200:150), table1/{displacement,grouping,singulation,mixed}
        (1 / 2 / a cluster of 3), table2/{displacement_3,displacement_5,grouping_3,grouping_5,
        singulation_2clusters,mixed}, unseen/{displacement,grouping,singulation,mixed}
        (115 x 34 x 34 mm, Table I settings). SCENE_PRESETS / MIXTURES hold the definitions.
    SceneSampler(setting: SceneSetting, env=None, split="train", name="")   # custom settings
    SceneSetting(task, n_objects=(lo, hi), n_clusters=0, cluster_size=3,
                 objects=ObjectDistribution(size_m, size_jitter_m=0, mass_kg=(0.06, 0.13),
                 friction=(0.3, 0.55), rgba), min_gap_m=0.02, cluster_gap_m=(0.0005, 0.004),
                 cluster_separation_m=0.06, goal_distance_m=(0.08, 0.22), group_distance_m=(0.10, 0.28),
                 singulation_push_m=0.12, reach_margin_m=0.03, gripper_clearance_m=0.03)
    Train and eval scenes come from disjoint seed streams: SeedSequence entropy is
    (split, crc32(preset name), seed), so split "eval" never reproduces a "train" scene.
    PromptSampler(PromptSamplerConfig()).sample(task, segmentation, camera, rng) -> Prompt
    resolve_prompt(prompt, segmentation, camera) -> TaskSpec

Rendering: the GL backend comes from ``MUJOCO_GL`` (``egl`` works on CPU here). Shadows and
multisampling are off by default (about 4x faster) and on with ``RenderConfig``.
"""

from upp.sim.camera import Intrinsics, PinholeCamera, world_camera
from upp.sim.config import (
    CameraConfig,
    EnvConfig,
    GoalThresholds,
    GripperConfig,
    PromptSamplerConfig,
    RenderConfig,
    wrist_camera_config,
)
from upp.sim.env import ENV_ID, ENV_VERSION, PushEnv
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
    "ENV_ID",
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
    "world_camera",
    "wrap_angle",
    "wrist_camera_config",
    "yaw_diff_mod_pi",
    "yaw_quat",
]
