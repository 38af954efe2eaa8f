"""Scene samplers: valid, reproducible scenes for every preset; train and eval streams disjoint."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from upp.camera import world_camera
from upp.sim import MIXTURES, SCENE_PRESETS, EnvConfig, SceneSetting, scene_sampler
from upp.sim.geometry import polygon_separation, rect_corners
from upp.sim.scenes import box_corners, footprint

SEEDS = range(25)
CFG = EnvConfig()
CAM = world_camera(CFG.table_camera, 320, 240)


def _in_workspace(points: np.ndarray, margin: float = 0.0) -> bool:
    (x0, x1), (y0, y1) = CFG.workspace_x_m, CFG.workspace_y_m
    return bool(
        np.all(points[:, 0] >= x0 + margin - 1e-12)
        and np.all(points[:, 0] <= x1 - margin + 1e-12)
        and np.all(points[:, 1] >= y0 + margin - 1e-12)
        and np.all(points[:, 1] <= y1 - margin + 1e-12)
    )


@pytest.mark.parametrize("name", sorted(SCENE_PRESETS))
def test_presets_give_valid_scenes(name: str):
    setting = SCENE_PRESETS[name]
    sampler = scene_sampler(name, CFG, split="eval")
    for seed in SEEDS:
        scene = sampler.sample(seed)
        n_cluster = setting.n_clusters * setting.cluster_size
        assert setting.n_objects[0] <= scene.n_objects - n_cluster <= setting.n_objects[1]
        assert scene.task.task == setting.task and scene.setting == name and scene.seed == seed
        feet = [footprint(o) for o in scene.objects]
        for i, j in itertools.combinations(range(scene.n_objects), 2):
            assert polygon_separation(feet[i], feet[j]) > 0.0, (name, seed, i, j)  # no overlap
        for o, f in zip(scene.objects, feet, strict=True):
            assert _in_workspace(f)
            assert np.all(CAM.in_image(CAM.project(box_corners(o))))  # wholly in the table image
            assert o.size_m == setting.objects.size_m
            assert setting.objects.mass_kg[0] <= o.mass_kg <= setting.objects.mass_kg[1]
        g = CFG.gripper
        grip = rect_corners(*scene.ee_start_xy_m, scene.ee_start_yaw_rad, g.palm_size_m[0], g.palm_size_m[1])
        assert all(polygon_separation(grip, f) >= setting.gripper_clearance_m - 1e-9 for f in feet)
        task = scene.task
        if task.task == "displacement":
            goal = np.array([task.goal_xy_m])
            assert _in_workspace(goal, setting.reach_margin_m) and np.all(
                CAM.in_image(CAM.project([*goal[0], 0.0]))
            )
            d = np.linalg.norm(goal[0] - scene.objects[task.source_index].pose[:2])
            assert setting.goal_distance_m[0] <= d <= setting.goal_distance_m[1]
            r = scene.objects[task.source_index].footprint_radius_m
            disc = rect_corners(*goal[0], 0.0, 2 * r, 2 * r)
            others = [f for k, f in enumerate(feet) if k != task.source_index]
            assert all(polygon_separation(disc, f) > 0 for f in others)  # the goal is clear
        elif task.task == "grouping":
            d = np.linalg.norm(
                scene.objects[task.source_index].pose[:2] - scene.objects[task.target_index].pose[:2]
            )
            assert setting.group_distance_m[0] <= d <= setting.group_distance_m[1]
        else:
            src = feet[task.source_index]
            gaps = [polygon_separation(src, f) for k, f in enumerate(feet) if k != task.source_index]
            assert min(gaps) < 0.01  # the source starts in a cluster
            assert abs(np.linalg.norm(task.direction_xy) - 1.0) < 1e-9


def test_cluster_members_touch_or_nearly_touch():
    sampler = scene_sampler("table1/singulation", CFG, split="train")
    for seed in SEEDS:
        feet = [footprint(o) for o in sampler.sample(seed).objects]
        nearest = [min(polygon_separation(f, g) for g in feet if g is not f) for f in feet]
        assert max(nearest) < 0.006 and min(nearest) > 0.0


def test_same_seed_same_scene_and_disjoint_splits():
    for name in ["train/displacement", "table2/singulation_2clusters", "train/mixed"]:
        train, evals = scene_sampler(name, CFG, "train"), scene_sampler(name, CFG, "eval")
        assert train.sample(4) == scene_sampler(name, CFG, "train").sample(4)
        assert train.sample(4) != train.sample(5)
        train_scenes = {train.sample(s) for s in range(10)}
        assert not train_scenes & {evals.sample(s) for s in range(10)}


def test_mixtures_cover_their_components():
    sampler = scene_sampler("train/mixed", CFG)
    settings = {sampler.sample(s).setting for s in range(30)}
    assert settings == set(MIXTURES["train/mixed"])


def test_unseen_objects_are_the_paper_size():
    scene = scene_sampler("unseen/grouping", CFG, "eval").sample(0)
    assert all(o.size_m == (0.115, 0.034, 0.034) for o in scene.objects)


def test_bad_settings_and_names_are_errors():
    with pytest.raises(ValueError, match="scene preset must be one of"):
        scene_sampler("table3/displacement")
    with pytest.raises(ValueError, match="split"):
        scene_sampler("table1/displacement", split="test")
    with pytest.raises(ValueError, match="at least 2 loose objects"):
        SceneSetting("grouping", (1, 3))
    with pytest.raises(ValueError, match="cluster"):
        SceneSetting("singulation", (0, 0))
    with pytest.raises(ValueError, match="non-negative int"):
        scene_sampler("table1/displacement").sample(-1)
