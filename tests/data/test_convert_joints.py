"""``upp-data convert-joints``: an OM-Y joint-space recording -> EE poses, a new dataset upp trains on."""

from __future__ import annotations

import numpy as np
import pytest

from tests.data import foreign
from tests.data.test_foreign_datasets import check_for, trains
from upp import keys
from upp.arm.dataset import arm_joint_columns
from upp.arm.kinematics import SIM_BASE_POS_M, forward, upp_rotation
from upp.data.reader import LeRobotReader
from upp.data_cli import main as data_main


def test_a_joint_space_recording_converts_to_ee_poses_and_trains(tmp_path, capsys):
    src = foreign.joint_space(foreign.copy_fixture(tmp_path / "joints"))
    before = LeRobotReader(src).fingerprint()
    status, out = check_for(src, capsys=capsys)
    assert status == 1 and "`upp-data convert-joints SRC --out DST`" in out
    dst = tmp_path / "ee"
    argv = ["convert-joints", str(src), "--out", str(dst), "--base-pos", *map(str, SIM_BASE_POS_M)]
    assert data_main(argv) == 0, capsys.readouterr().err

    out_reader = LeRobotReader(dst)
    out_reader.validate(decode=True)
    assert out_reader.features[keys.STATE]["shape"] == [7] and out_reader.features[keys.ACTION]["shape"] == [
        7
    ]
    joints = LeRobotReader(src).read_columns([keys.STATE])[keys.STATE].astype(np.float64)
    state = out_reader.read_columns([keys.STATE, keys.ACTION])[keys.STATE].astype(np.float64)
    # frame 0 of episode 0 is the simulator's home: EE at (0.30, 0, 0.008) m, yaw 0, tool down
    np.testing.assert_allclose(state[0, :3], [0.30, 0.0, 0.008], atol=2e-3)
    np.testing.assert_allclose(np.abs(state[0, 3:]), [1, 0, 0, 0], atol=2e-3)
    for row in (5, 13, 21):  # every frame: forward kinematics of its six arm joints
        pos, rot = forward(joints[row, :6])
        np.testing.assert_allclose(state[row, :3], pos + np.array(SIM_BASE_POS_M), rtol=1e-5, atol=1e-6)
        w, x, y, z = state[row, 3:]
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        np.testing.assert_allclose(r, upp_rotation(rot), atol=1e-5)
    assert LeRobotReader(src).fingerprint() == before
    status, out = check_for(dst, capsys=capsys)
    assert status == 0, out
    trains(tmp_path, dst)


def test_joint_columns_are_found_by_name_or_refused():
    assert arm_joint_columns(["gripper", *[f"joint{j}.pos" for j in range(1, 7)]], 7, "s") == [
        1,
        2,
        3,
        4,
        5,
        6,
    ]
    assert arm_joint_columns(None, 8, "s") == [0, 1, 2, 3, 4, 5]
    with pytest.raises(ValueError, match=r"need one component named like 'joint4'"):
        arm_joint_columns(["joint1", "joint2", "joint3", "joint5", "joint6", "joint16"], 6, "s")


def test_an_omy_recording_goes_from_refused_to_trained(tmp_path, capsys):
    """The authors' OM-Y layout end to end: 15 fps, cam_wrist / cam_scene1 / cam_scene2, 8-D joint
    state, free-text tasks, no prompt, no object poses. Refused (naming each feature), then
    converted (convert-joints) and annotated (annotate on cam_scene1): it trains the prompt preset."""
    src = foreign.upp_dataset_at_fps(tmp_path / "rec", 15, [1.0, 0.8, 1.2], ["displacement"] * 3)
    foreign.rename_features(src, {keys.IMAGE_TABLE: "observation.images.cam_scene1"})
    foreign.rename_features(src, {keys.IMAGE_WRIST: "observation.images.cam_wrist"})
    foreign.copy_camera(src, "observation.images.cam_scene1", "observation.images.cam_scene2")
    foreign.drop_feature(src, keys.PROMPT)
    foreign.drop_feature(src, keys.ENV_STATE)
    foreign.joint_space(src)
    foreign.set_tasks(
        src, ["push the red block to the corner", "group the two blocks", "separate the blue block"]
    )
    status, out = check_for(src, "data/features=omy", capsys=capsys)
    assert status == 1
    assert "fps     15 resampled to the 10 Hz control rate" in out
    assert "camera observation.images.cam_scene2 IGNORED" in out
    assert "state 'observation.state' is float32 [8]" in out and "needs the prompt" in out
    assert data_main(["convert-joints", str(src), "--out", str(tmp_path / "ee")]) == 0
    status, out = check_for(
        tmp_path / "ee", "data/features=omy", "model/conditioning=goal_image", capsys=capsys
    )
    assert status == 0, out  # goal-image conditioning needs no prompt: trainable already
    argv = [
        "annotate",
        str(tmp_path / "ee"),
        "--out",
        str(tmp_path / "ready"),
        "--table",
        "observation.images.cam_scene1",
    ]
    for e, task in enumerate(["displacement", "grouping", "singulation"]):
        argv += ["--prompt", str(e), task, "10", "20", "40", "30"]
    assert data_main(argv) == 0, capsys.readouterr().err
    status, out = check_for(tmp_path / "ready", "data/features=omy", capsys=capsys)
    assert status == 0, out
    trains(tmp_path, tmp_path / "ready", "data/features=omy")
