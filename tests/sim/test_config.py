"""EnvConfig: the Hydra config equals the documented defaults; bad values fail at construction."""

from __future__ import annotations

import pytest
from hydra.utils import instantiate

from upp.camera import CameraConfig
from upp.sim import EnvConfig, GoalThresholds, ObjectSpec, PromptSamplerConfig, PushEnv, TaskSpec
from upp.sim.config import GripperConfig


def test_default_yaml_equals_dataclass_defaults(tmp_path):
    from tests.hydra_utils import compose_config

    cfg = instantiate(compose_config("eval", ["checkpoint=x"], tmp_path).env)
    unseen = instantiate(compose_config("eval", ["checkpoint=x", "env=unseen"], tmp_path).env)
    assert cfg == EnvConfig()
    assert unseen.scene == "unseen/mixed" and unseen.scene_split == "eval"


def test_env_builds_from_every_env_config(conf_dir, tmp_path):
    from tests.hydra_utils import compose_config

    for path in sorted((conf_dir / "env").glob("*.yaml")):
        cfg = instantiate(compose_config("eval", ["checkpoint=x", f"env={path.stem}"], tmp_path).env)
        env = PushEnv(cfg)
        env.close()


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: EnvConfig(workspace_x_m=(0.45, 0.15)), "workspace_x_m must be an interval"),
        (lambda: EnvConfig(physics_dt_s=0.003), "integer number of physics steps"),
        (lambda: EnvConfig(workspace_y_m=(-0.6, 0.3)), "must lie on the table"),
        (lambda: EnvConfig(max_step_m=0.0), "max_step_m must be a positive"),
        (lambda: EnvConfig(scene_split="test"), "scene_split"),
        (lambda: CameraConfig(pos_m=(0.0, 1.0)), "pos_m must be 3 finite numbers"),
        (lambda: CameraConfig(attach="arm"), "attach"),
        (lambda: PromptSamplerConfig(kind="gpt"), "env.prompt.kind must be one of"),
        (
            lambda: PromptSamplerConfig(noise_px="4"),
            r"env.prompt.noise_px must be a finite number >= 0.0, got '4'",
        ),
        (lambda: PromptSamplerConfig(noise_px=[4, 4]), r"env.prompt.noise_px .*got \[4, 4\]"),
        (lambda: PromptSamplerConfig(noise_px=-1.0), "env.prompt.noise_px"),
        (lambda: PromptSamplerConfig(noise_px=True), "env.prompt.noise_px"),
        (lambda: PromptSamplerConfig(singulation_length_m=float("inf")), "env.prompt.singulation_length_m"),
        (
            lambda: PromptSamplerConfig(min_visible_px=2.5),
            "env.prompt.min_visible_px must be an integer >= 1",
        ),
        (lambda: GripperConfig(mass_kg=True), "mass_kg must be a positive number"),
        (lambda: GoalThresholds(displacement_eps_m=-0.01), "displacement_eps_m"),
        (lambda: ObjectSpec(0.3, 0.0, float("nan")), "theta_rad must be finite"),
        (lambda: ObjectSpec(0.3, 0.0, 0.0, mass_kg=0.0), "mass_kg"),
        (lambda: TaskSpec("displacement", 0), "needs goal_xy_m"),
        (lambda: TaskSpec("grouping", 1, target_index=1), "distinct"),
        (lambda: TaskSpec("singulation", 0, direction_xy=(0.0, 0.0)), "non-zero"),
        (lambda: TaskSpec("pushing", 0), "task must be one of"),
    ],
)
def test_bad_values_are_rejected(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_unknown_scene_preset_fails_at_env_construction():
    with pytest.raises(ValueError, match="scene preset"):
        PushEnv(EnvConfig(scene="table9/mixed"))


def test_a_scalar_noise_px_of_any_number_type_is_a_valid_config():
    """``env.prompt.noise_px=4`` reaches the dataclass as an int; it is a valid standard deviation."""
    cfg = PromptSamplerConfig(noise_px=4)
    assert cfg.noise_px == 4.0 and isinstance(cfg.noise_px, float)
