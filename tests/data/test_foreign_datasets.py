"""Training on LeRobot datasets that do not look like upp's (issue 22): through the feature map, or
refused by ``upp-data check --for`` with a message naming the feature, before any training.

Fixtures (``tests/data/foreign.py``): rewrites of the LeRobot-written fixture (other camera names
and a third camera, free-text tasks, no prompt, 8-D joint state, images inside the parquet) and a
30 fps dataset written by upp's writer.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.data import foreign
from tests.data.conftest import LEROBOT_FIXTURE
from tests.hydra_utils import compose_config
from upp import keys
from upp.data.datamodule import PushDataModule
from upp.data.feature_map import FeatureMap
from upp.data.plan import Needs
from upp.data.reader import DatasetError, LeRobotReader
from upp.data_cli import main as data_main
from upp.lit import PolicyModule
from upp.prompt import TASKS
from upp.train import train

OMY_CAMERAS = {
    keys.IMAGE_TABLE: "observation.images.cam_scene1",
    keys.IMAGE_WRIST: "observation.images.cam_wrist",
}
FREE_TEXT = [
    "Push the red block to the left edge",
    "push the blue block next to the red one",
    "move the green block forward",
    "separate the yellow block from the others",
]


def omy_layout(root: Path) -> Path:
    """The OM-Y camera names, with a third camera (cam_scene2)."""
    foreign.rename_features(foreign.copy_fixture(root), OMY_CAMERAS)
    return foreign.copy_camera(root, OMY_CAMERAS[keys.IMAGE_TABLE], "observation.images.cam_scene2")


def train_config(tmp_path: Path, root: Path, *overrides: str):
    return compose_config(
        "train",
        [
            "experiment=tiny",
            "debug=fdr",
            "trainer.fast_dev_run=2",
            "data=lerobot",
            f"data.root={root}",
            f"data.cache_root={tmp_path / 'cache'}",
            "data.num_workers=0",
            "data.batch_size=4",
            "data.val_fraction=0.3",
            *overrides,
        ],
        output_dir=tmp_path,
    )


def trains(tmp_path: Path, root: Path, *overrides: str) -> None:
    metrics = train(train_config(tmp_path, root, *overrides))
    assert metrics["global_step"] == 2
    assert math.isfinite(metrics["train/loss"]) and math.isfinite(metrics["val/loss"])


def check_for(root: Path, *overrides: str, capsys) -> tuple[int, str]:
    """``upp-data check root --for experiment=tiny *overrides`` (another experiment= replaces tiny)."""
    preset = [] if any(o.startswith("experiment=") for o in overrides) else ["experiment=tiny"]
    status = data_main(["check", str(root), "--for", *preset, *overrides])
    return status, capsys.readouterr().out


def refused_before_training(tmp_path: Path, root: Path, monkeypatch, *overrides: str) -> DatasetError:
    def no_step(*args, **kwargs):
        raise AssertionError("a training step ran on a dataset that cannot train")

    monkeypatch.setattr(PolicyModule, "training_step", no_step)
    with pytest.raises(DatasetError) as err:
        train(train_config(tmp_path, root, *overrides))
    return err.value


# ---------------------------------------------------------------------------- feature map


def test_the_omy_preset_maps_cameras_and_free_text_tasks():
    cfg = compose_config("train", ["data=lerobot", "data/features=omy"])
    fmap = PushDataModule(root="x", features=cfg.data.features).features
    assert fmap.camera("table") == "observation.images.cam_scene1"
    assert fmap.camera("wrist") == "observation.images.cam_wrist" and fmap.env_state is None
    assert [fmap.skill(t) for t in FREE_TEXT] == ["displacement", "grouping", "displacement", "singulation"]
    assert fmap.skill("wave at the camera") is None
    assert fmap.ignored_cameras([*OMY_CAMERAS.values(), "observation.images.cam_scene2"]) == [
        "observation.images.cam_scene2"
    ]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cameras": {"wrist": "a"}}, "needs a 'table' camera"),
        ({"cameras": {"table": "a", "side": "b"}}, "roles must be among ['table', 'wrist'], got ['side']"),
        ({"tasks": {"push.*": "pushing"}}, "data.features.tasks['push.*'] must be one of"),
        ({"tasks": {"push(": "grouping"}}, "'push(' is not a regular expression"),
    ],
)
def test_a_bad_feature_map_is_refused_naming_the_setting(kwargs, message):
    with pytest.raises(ValueError, match=None) as err:
        FeatureMap(**kwargs)
    assert message in str(err.value)


# ---------------------------------------------------------------------------- acceptance


def test_omy_camera_names_train_through_the_preset_and_the_extra_camera_is_reported(tmp_path, capsys, caplog):
    root = omy_layout(tmp_path / "omy")
    status, out = check_for(root, capsys=capsys)  # upp's own key names: refused, naming the camera
    assert status == 1
    assert "camera 'table' maps to 'observation.images.table', which the dataset lacks" in out
    assert (
        "'observation.images.cam_scene1', 'observation.images.cam_wrist', 'observation.images.cam_scene2'"
        in out
    )
    status, out = check_for(root, "data/features=omy", capsys=capsys)
    assert status == 0, out
    assert "camera table  observation.images.cam_scene1 64x48" in out
    assert "camera observation.images.cam_scene2 IGNORED" in out
    with caplog.at_level("WARNING", logger="upp.data.datamodule"):
        trains(tmp_path, root, "data/features=omy")
    assert any("cam_scene2 IGNORED" in r.getMessage() for r in caplog.records)


def test_free_text_tasks_are_refused_without_rules_and_train_with_them(tmp_path, capsys):
    root = foreign.set_tasks(foreign.copy_fixture(tmp_path / "text"), FREE_TEXT)
    status, out = check_for(root, capsys=capsys)
    assert status == 1 and "map to none of the skills" in out and "data.features.tasks" in out
    with_rules = [
        "data/features=omy",
        "data.features.cameras.table=observation.images.table",
        "data.features.cameras.wrist=observation.images.wrist",
    ]
    status, out = check_for(root, *with_rules, capsys=capsys)
    assert status == 0, out
    assert "task    'push the blue block next to the red one' x1 -> grouping" in out
    trains(tmp_path, root, *with_rules)


def test_a_dataset_without_prompts_trains_goal_image_and_none_but_not_prompt(tmp_path, capsys, monkeypatch):
    root = foreign.drop_feature(foreign.copy_fixture(tmp_path / "np"), keys.PROMPT)
    status, out = check_for(root, capsys=capsys)
    assert status == 1 and "needs the prompt 'observation.prompt', which the dataset lacks" in out
    assert "upp-data annotate" in out
    err = refused_before_training(tmp_path / "p", root, monkeypatch)
    assert "observation.prompt" in err.problem
    monkeypatch.undo()
    for conditioning in ("goal_image", "none"):
        status, out = check_for(root, f"model/conditioning={conditioning}", capsys=capsys)
        assert status == 0 and "prompt  none (not needed by this policy)" in out
        trains(tmp_path / conditioning, root, f"model/conditioning={conditioning}")


def test_joint_space_state_is_refused_naming_the_feature_and_the_conversion(tmp_path, capsys, monkeypatch):
    root = foreign.joint_space(foreign.copy_fixture(tmp_path / "joints"))
    status, out = check_for(root, capsys=capsys)
    assert status == 1
    assert "state 'observation.state' is float32 [8]" in out and "action 'action' is float32 [8]" in out
    assert "joint space" in out and "forward kinematics" in out
    assert "observation.state" in refused_before_training(tmp_path, root, monkeypatch).problem


def test_images_in_the_parquet_decode_check_and_train(tmp_path, capsys):
    root = foreign.images_in_parquet(foreign.copy_fixture(tmp_path / "img"))
    assert data_main(["check", str(root), "--decode"]) == 0
    out = capsys.readouterr().out
    assert out.strip().endswith("(all frames decoded, 2 camera(s) as images in the parquet)")
    reader = LeRobotReader(root)
    grey = [float(f.mean()) for f in reader.episode_frames(keys.IMAGE_TABLE, 3)]
    np.testing.assert_allclose(grey, 20 * np.arange(7) + 15, atol=2.0)  # the fixture's frames
    status, out = check_for(root, capsys=capsys)
    assert status == 0 and "camera table  observation.images.table 64x48 (images inside the parquet)" in out
    trains(tmp_path, root)


def test_an_undecodable_image_in_the_parquet_is_refused_naming_the_frame(tmp_path, capsys, monkeypatch):
    root = foreign.images_in_parquet(foreign.copy_fixture(tmp_path / "img"))
    relpath = foreign.corrupt_image(root, keys.IMAGE_WRIST, episode=1, frame=2)
    assert data_main(["check", str(root), "--decode"]) == 1
    err = capsys.readouterr().err
    assert f"{relpath}: episode 1 frame 2: observation.images.wrist holds no decodable image bytes" in err
    assert "episode 1 frame 2" in refused_before_training(tmp_path, root, monkeypatch).problem


def test_object_presets_refuse_env_state_of_another_width(tmp_path, capsys):
    """LeRobot's sims record a 9-D environment state; the object presets read 6 x 4 object poses."""
    root = foreign.copy_fixture(tmp_path / "env9")
    foreign.reshape_vectors(root, {keys.ENV_STATE: [f"e{i}" for i in range(9)]})
    status, out = check_for(root, "experiment=cpu", capsys=capsys)
    assert status == 1 and "object poses 'observation.environment_state' is float32 [9]" in out
    assert "upp needs 24-D object poses" in out
    assert "camera table  observation.images.table 64x48, resized to 128x96" in out  # the preset's images
    status, out = check_for(root, capsys=capsys)  # the tiny preset reads no object poses
    assert status == 0 and "objects observation.environment_state not read by this policy" in out


@pytest.mark.slow  # ~13 s on 2 loaded cores: a fresh interpreter imports torch, Lightning and Hydra
def test_the_console_script_checks_the_lerobot_fixture(tmp_path):
    ok = subprocess.run(
        [sys.executable, "-m", "upp.data_cli", "check", str(LEROBOT_FIXTURE), "--for", "experiment=tiny"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0, ok.stderr
    assert "CAN TRAIN" in ok.stdout and "fps     10 = the control rate" in ok.stdout


# ---------------------------------------------------------------------------- frame rate


def test_a_30_fps_dataset_is_read_on_the_10_hz_timeline(tmp_path):
    """Windows span the same seconds as at 10 Hz, checked against the source's timestamps."""
    root = foreign.upp_dataset_at_fps(tmp_path / "fps30", 30, [2.0, 1.5, 1.0])
    dm = PushDataModule(root, val_fraction=0.0, num_workers=0, n_obs_steps=2, horizon=16, **_small(tmp_path))
    dm.setup("fit")
    ds = dm.train_set
    assert len(ds) == 21 + 16 + 11  # 10 Hz steps of 2.0, 1.5 and 1.0 s episodes
    reader = LeRobotReader(root)
    source_t = reader.read_columns(["timestamp"])["timestamp"].astype(np.float64)
    starts = reader.episodes["dataset_from_index"].to_numpy()
    for e, k in [(0, 0), (0, 1), (0, 7), (1, 15), (2, 3)]:
        sample = ds[int(ds.table.starts[e]) + k]
        obs_t = sample[keys.STATE][:, 0].double().numpy()
        np.testing.assert_allclose(obs_t, np.maximum([k - 1, k], 0) / 10, atol=1e-6)
        # images: the source frame whose timestamp is that time (30 fps: frame 3k)
        rows = starts[e] + 3 * np.maximum([k - 1, k], 0)
        np.testing.assert_allclose(source_t[rows], obs_t, atol=1e-6)
        cache = ds.frames[keys.IMAGE_TABLE]
        np.testing.assert_array_equal(sample[keys.IMAGE_TABLE].numpy(), cache[rows])
        # actions: 16 control steps 0.1 s apart, each the command that targets the next step
        act_t = sample[keys.ACTION][:, 1].double().numpy()
        pad = sample[keys.ACTION_IS_PAD].numpy()
        want = k / 10 + np.arange(16) / 10 + 0.1 - 1 / 30
        end = reader.episodes["length"][e] - 1
        np.testing.assert_allclose(act_t[~pad], np.minimum(want, end / 30)[~pad], atol=1e-5)
        if want[-1] <= end / 30:  # the whole chunk inside the episode: 1.5 s, as at 10 Hz
            assert act_t[-1] - act_t[0] == pytest.approx(1.5, abs=1e-5) and not pad.any()


def _small(tmp_path: Path) -> dict:
    return dict(batch_size=4, image_height=48, image_width=64, cache_root=tmp_path / "cache")


def test_a_30_fps_dataset_trains_and_is_refused_without_resampling(tmp_path, capsys):
    root = foreign.upp_dataset_at_fps(tmp_path / "fps30", 30, [2.0, 1.5, 1.0])
    trains(tmp_path, root)
    status, out = check_for(root, "data.features.resample=false", capsys=capsys)
    assert status == 1 and "recorded at 30 fps and the policy controls at 10 Hz" in out


def test_a_slower_dataset_is_refused_naming_both_rates(tmp_path):
    root = foreign.upp_dataset_at_fps(tmp_path / "fps5", 5, [1.0, 1.0])
    dm = PushDataModule(root, val_fraction=0.0, num_workers=0, **_small(tmp_path))
    dm.require(Needs())
    with pytest.raises(DatasetError, match=r"recorded at 5 fps and the policy controls at 10 Hz"):
        dm.setup("fit")


# ---------------------------------------------------------------------------- small datasets


def test_three_episodes_of_three_skills_keep_one_for_validation(tmp_path, caplog):
    """One episode per skill: no skill can spare one, so one episode validates, with a warning."""
    root = foreign.upp_dataset_at_fps(tmp_path / "three", 10, [1.0, 1.0, 1.0], list(TASKS))
    dm = PushDataModule(root, val_fraction=0.1, num_workers=0, **_small(tmp_path))
    with caplog.at_level("WARNING", logger="upp.data.windows"):
        dm.setup("fit")
    assert len(dm.val_set) == 11 and len(dm.train_set) == 22  # one 1 s episode validates
    assert any("gives no task a validation episode (3 episodes)" in r.getMessage() for r in caplog.records)
    one = foreign.upp_dataset_at_fps(tmp_path / "one", 10, [1.0])
    with pytest.raises(ValueError, match=r"set data.val_fraction=0 to train without validation"):
        PushDataModule(one, val_fraction=0.1, num_workers=0, **_small(tmp_path)).setup("fit")


def test_a_camera_the_policy_reads_must_be_mapped_and_unread_ones_are_not_decoded(tmp_path, capsys):
    status, out = check_for(LEROBOT_FIXTURE, "data.features.cameras.wrist=null", capsys=capsys)
    assert status == 1 and "reads the wrist camera, which data.features.cameras.wrist does not map" in out
    assert "camera observation.images.wrist IGNORED" in out
    dm = PushDataModule(LEROBOT_FIXTURE, val_fraction=0.0, num_workers=0, **_small(tmp_path))
    dm.require(Needs(cameras=(), env_state=True, prompt=False, goal_image=False))  # an object-pose policy
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert not any(k.startswith("observation.images.") for k in batch) and keys.GOAL not in batch
    assert batch[keys.ENV_STATE].shape == (4, 2, keys.ENV_STATE_DIM)
    assert not list((tmp_path / "cache").rglob("*.u8"))  # no camera decoded
