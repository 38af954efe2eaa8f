"""The robot config group and the deploy config: composed as upp-deploy composes them, bad values refused."""

from __future__ import annotations

import pytest

from tests.hydra_utils import compose_config
from upp.robot.deploy import make_prompt
from upp.robot.omy import OmyConfig
from upp.robot.robots import Robot, omy_config, open_robot


def test_the_robot_group_composes_for_the_rig_and_the_simulation(tmp_path):
    omy = compose_config(
        "deploy", ["checkpoint=cpu_x3", "robot=omy", "robot.url=ws://10.0.0.2:9090"], tmp_path
    )
    config = omy_config(omy.robot)
    assert config.url == "ws://10.0.0.2:9090" and config.joint_names[-1] == "rh_r1_joint"
    assert config.topic("table") == "/camera/camera_scene1/color/image_raw/compressed"
    assert config.object_poses_topic is None and list(omy.robot.base_pos_m) == [0.0, 0.0, 0.0]
    sim = compose_config("deploy", ["checkpoint=cpu_x3"], tmp_path)
    assert sim.robot.kind == "sim" and omy_config(sim.robot).object_poses_topic == "/upp/object_poses"
    assert sim.safety.dry_run is False and sim.guard.z_m == [0.005, 0.08]


def test_a_policy_reading_object_poses_needs_a_tracker_topic_on_the_rig(tmp_path):
    cfg = compose_config("deploy", ["checkpoint=cpu_x3", "robot=omy"], tmp_path)
    with (
        pytest.raises(ValueError, match="object_poses_topic is null: give the topic of an object tracker"),
        open_robot(cfg.robot, needs_objects=True),
    ):
        pass


def test_bad_robot_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"robot\.url must be a websocket URL"):
        OmyConfig(url="http://robot:9090")
    with pytest.raises(ValueError, match="7 distinct names"):
        OmyConfig(joint_names=("joint1", "joint1", "j3", "j4", "j5", "j6", "g"))
    cfg = compose_config("deploy", ["checkpoint=cpu_x3", "robot.kind=ur5"], tmp_path)
    with (
        pytest.raises(ValueError, match=r"robot.kind must be one of \['omy', 'sim'\], got 'ur5'"),
        open_robot(cfg.robot, needs_objects=False),
    ):
        pass
    cfg = compose_config("deploy", ["checkpoint=cpu_x3", "+robot.server.colour=red"], tmp_path)
    with (
        pytest.raises(ValueError, match=r"robot.server has unknown keys \['colour'\]"),
        open_robot(cfg.robot, needs_objects=False),
    ):
        pass


def test_the_prompt_comes_from_the_command_line_or_the_simulated_scene(tmp_path):
    rig = Robot(backend=None, url="ws://robot:9090")
    cfg = compose_config(
        "deploy",
        ["checkpoint=cpu_x3", "prompt.task=grouping", "prompt.u1=[10,20]", "prompt.u2=[300,200]"],
        tmp_path,
    )
    prompt = make_prompt(cfg.prompt, (240, 320), rig)
    assert prompt.task == "grouping" and prompt.image_size == (320, 240) and prompt.u2 == (300.0, 200.0)
    cfg = compose_config("deploy", ["checkpoint=cpu_x3", "prompt.task=scene"], tmp_path)
    with pytest.raises(ValueError, match=r"prompt\.task=scene takes the simulated scene's prompt"):
        make_prompt(cfg.prompt, (240, 320), rig)
    cfg = compose_config(
        "deploy",
        ["checkpoint=cpu_x3", "prompt.task=singulation", "prompt.u1=[10,20]", "prompt.u2=[10,20]"],
        tmp_path,
    )
    with pytest.raises(ValueError, match=r"prompt: .*prompt.u1=\[x,y\]"):
        make_prompt(cfg.prompt, (240, 320), rig)
