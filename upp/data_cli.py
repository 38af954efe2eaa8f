"""``upp-data``: the dataset commands of ``upp.data.cli``, plus two that need more than ``upp.data``:

    upp-data check PATH --for experiment=tiny [model/conditioning=goal_image data/features=omy ...]
    upp-data convert-joints SRC --out DST [--base-pos X Y Z]   joint space -> EE poses (upp.arm.dataset)

``check --for``
composes the training config those overrides give (``upp-train``'s, with ``data=lerobot
data.root=PATH``), builds its policy to learn what it reads (cameras, object poses, prompt, goal
image) and reports, before any training, whether the dataset can train it: cameras used and
ignored, the frame rate and what happens to it, tasks and the skills they map to, the prompt, the
episodes kept and the validation split. Exit status 1 when it cannot, each problem naming the
feature and what would fix it. These live above ``upp.data`` (they build a policy, run the arm's
kinematics); ``python -m upp.data_cli`` runs them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException
from hydra.utils import instantiate
from omegaconf import DictConfig, open_dict

from upp.cli import CONFIG_DIR
from upp.data.cli import build_parser, check, run
from upp.data.feature_map import as_feature_map
from upp.data.plan import Needs, ReadPlan, plan_reading
from upp.data.reader import DatasetError, LeRobotReader
from upp.data.synthetic import resolve_tasks
from upp.data.windows import select_episodes, split_episodes


def training_config(root: Path, overrides: Sequence[str]) -> DictConfig:
    """``upp-train``'s config for ``overrides`` on the dataset at ``root`` (``data=lerobot``)."""
    GlobalHydra.instance().clear()
    escaped = str(Path(root).resolve()).replace("\\", "\\\\").replace("'", "\\'")
    with initialize_config_dir(config_dir=str(Path(CONFIG_DIR).resolve()), version_base="1.3"):
        cfg = compose(
            "train",
            overrides=["data=lerobot", *overrides, f"data.root='{escaped}'"],
            return_hydra_config=True,
        )
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(Path.cwd())
        cfg.hydra.runtime.cwd = str(Path.cwd())
    HydraConfig.instance().set_config(cfg)
    return cfg


def _split_line(plan: ReadPlan, reader: LeRobotReader, cfg: DictConfig) -> str:
    """Episodes kept for ``data.tasks`` and the validation split, as training will draw it
    (problems are appended to ``plan``)."""
    tasks_cfg = cfg.data.get("tasks", "all")
    wanted = resolve_tasks(tasks_cfg if isinstance(tasks_cfg, str) else list(tasks_cfg))
    names = [s or t for s, t in zip(plan.skills, reader.episode_tasks(), strict=True)]
    chosen = select_episodes(names, wanted, keep_unmapped=tasks_cfg == "all" and plan.prompt is None)
    if len(chosen) == 0:
        plan.problems.append(f"no episode has a task of data.tasks={list(wanted)}")
        return "episodes none kept"
    fraction = float(cfg.data.val_fraction)
    train, val = split_episodes(chosen, names, fraction, int(cfg.data.seed), at_least_one=True)
    if fraction > 0 and len(val) == 0:
        plan.problems.append(
            f"data.val_fraction={fraction} leaves no validation episode out of {len(chosen)}: "
            "set data.val_fraction=0 to train without validation"
        )
    return (
        f"episodes {len(chosen)} of {reader.num_episodes} kept for data.tasks={tasks_cfg}: "
        f"{len(train)} train / {len(val)} val (data.val_fraction={fraction})"
    )


def check_for(root: Path, overrides: Sequence[str], decode: bool = False) -> ReadPlan:
    """Validate ``root``, print its summary and whether it can train the ``overrides`` preset."""
    reader = check(root, decode)
    cfg = training_config(root, overrides)
    policy = instantiate(cfg.model)
    needs = Needs.of_policy(policy)
    fmap = as_feature_map(cfg.data.get("features"))
    image_hw = (int(cfg.data.image_height), int(cfg.data.image_width))
    plan = plan_reading(reader, fmap, needs, image_hw=image_hw)
    split = _split_line(plan, reader, cfg)
    print(f"for {' '.join(overrides)} ({needs.what}); feature map: {fmap.describe()}")
    print(plan.report())
    print(f"  {split}")
    if plan.ok:
        print("CAN TRAIN: every input this policy reads is in the dataset")
    else:
        print(f"CANNOT TRAIN: {len(plan.problems)} problem(s) above (CANNOT)")
    return plan


def main(argv: Sequence[str] | None = None) -> int:
    def add_for(check_parser: argparse.ArgumentParser) -> None:
        check_parser.add_argument(
            "--for",
            dest="for_overrides",
            nargs="+",
            metavar="OVERRIDE",
            help="upp-train overrides (e.g. experiment=tiny model/conditioning=goal_image): can it train that?",
        )

    def add_convert(sub: argparse._SubParsersAction) -> None:
        p = sub.add_parser("convert-joints", help="joint-space OM-Y state/action -> EE poses (a new dataset)")
        p.add_argument("path", type=Path)
        p.add_argument("--out", type=Path, required=True)
        p.add_argument(
            "--base-pos",
            type=float,
            nargs=3,
            default=[0.0, 0.0, 0.0],
            metavar=("X", "Y", "Z"),
            help="the robot base in the world frame, m (the rig: 0 0 0; the simulator: 0 0 -0.092)",
        )

    args = build_parser(add_for, add_convert).parse_args(argv)
    if args.command == "convert-joints":
        from upp.arm.dataset import convert_joint_dataset

        try:
            print(convert_joint_dataset(args.path, args.out, tuple(args.base_pos)))
        except (DatasetError, ValueError) as e:
            print(f"upp-data convert-joints: error: {e}", file=sys.stderr)
            return 1
        return 0
    if args.command != "check" or not args.for_overrides:
        return run(args)
    try:
        return 0 if check_for(args.path, args.for_overrides, args.decode).ok else 1
    except (DatasetError, ValueError, KeyError, HydraException) as e:
        print(f"upp-data check: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
