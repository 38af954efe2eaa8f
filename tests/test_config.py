"""Every option of every config group composes, and what it configures can be built."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra.errors import InstantiationException
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf

from tests.conftest import CONF_DIR
from tests.hydra_utils import compose_config
from upp.train import run_config

# group -> the root config that selects it. A new group on disk without an entry here fails the test.
GROUP_ROOTS = {
    "callbacks": "train",
    "data": "train",
    "data/features": "train",
    "debug": "train",
    "experiment": "train",
    "hydra/launcher": "train",
    "logger": "train",
    "model": "train",
    "model/conditioning": "train",
    "model/denoiser": "train",
    "model/encoder": "train",
    "model/objective": "train",
    "optim": "train",
    "paths": "train",
    "trainer": "train",
    "env": "train",
    "collect": "collect",
    "eval/suite": "eval",
    "guard": "eval",
    "expert": "collect",
    "robot": "deploy",
    "clean/suite": "clean",
}
# Groups that exist only under another group's option (the feature map of data=lerobot).
NEEDS_OVERRIDES = {"data/features": ["data=lerobot"]}
# Groups placed at another package than their path in their root's defaults list.
PACKAGES = {"eval/suite": "suite", "clean/suite": "suite"}
# Groups that are not real defaults-list groups of a root (hydra's own run-dir settings).
NOT_GROUPS = {"hydra"}
NEEDS_GPU = {("trainer", "gpu"), ("trainer", "ddp")}


def _options() -> list[tuple[str, str]]:
    found = []
    for yaml in sorted(CONF_DIR.rglob("*.yaml")):
        rel = yaml.relative_to(CONF_DIR)
        if len(rel.parts) == 1:
            continue  # a root config
        group = str(rel.parent)
        if group in NOT_GROUPS:
            continue
        found.append((group, yaml.stem))
    return found


OPTIONS = _options()


def test_every_group_on_disk_is_tested():
    groups = {g for g, _ in OPTIONS}
    missing = sorted(groups - set(GROUP_ROOTS))
    assert not missing, f"add these config groups to GROUP_ROOTS: {missing}"


def _node(cfg: DictConfig, group: str) -> object:
    path = PACKAGES.get(group, group.replace("/", "."))
    if group.startswith("model/"):
        return cfg.model  # sub-groups of the model are only meaningful in the whole policy
    return OmegaConf.select(cfg, path)


@pytest.mark.parametrize(("group", "option"), OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_option_composes_and_instantiates(group: str, option: str, tmp_path: Path):
    root = GROUP_ROOTS[group]
    if not (CONF_DIR / f"{root}.yaml").exists():
        pytest.fail(f"root config {root}.yaml is missing")
    if group == "hydra/launcher":
        if option == "slurm":
            pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="needs the [cluster] extra")
        cfg = compose_config(root, [f"hydra/launcher={option}"], output_dir=tmp_path)
        get_class(cfg.hydra.launcher._target_)
        return
    selector = f"{group}@{PACKAGES[group]}" if group in PACKAGES else group
    composed = compose_config(
        root, [*NEEDS_OVERRIDES.get(group, []), f"{selector}={option}"], output_dir=tmp_path
    )
    cfg = OmegaConf.create(run_config(composed))  # every interpolation resolves
    if group in ("experiment", "debug"):
        return  # presets only override other groups, which are tested on their own and end-to-end
    node = _node(cfg, group)
    if (group, option) in NEEDS_GPU and not torch.cuda.is_available():
        get_class(node._target_)
        return
    if group == "trainer":
        instantiate(node, logger=False, enable_checkpointing=False)
        return
    if isinstance(node, DictConfig) and "_target_" in node:
        instantiate(node)
    elif isinstance(node, DictConfig):
        for child in node.values():
            if isinstance(child, DictConfig) and "_target_" in child:
                instantiate(child)


def test_upp_train_cfg_job_prints_the_composed_config():
    """The console entry point itself: `upp-train --cfg job` prints YAML and exits 0."""
    exe = Path(sys.executable).with_name("upp-train")
    assert exe.exists(), f"console script missing next to {sys.executable}: pip install -e ."
    out = subprocess.run([str(exe), "--cfg", "job"], capture_output=True, text=True, timeout=120, check=True)
    cfg = OmegaConf.create(out.stdout)
    assert cfg.shape.horizon == 16 and cfg.shape.n_obs_steps == 2
    assert "_target_" in cfg.model and "_target_" in cfg.data


# ---------------------------------------------------------------- typed values name their key (issue 18)
def _instantiate_error(node: DictConfig) -> BaseException:
    """The error behind Hydra's InstantiationException when ``node`` is instantiated."""
    with pytest.raises(InstantiationException) as info:
        instantiate(node)
    return info.value.__cause__


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("data.batch_size=abc", "data.batch_size must be an integer >= 1, got 'abc'"),
        ("data.batch_size=2.5", "data.batch_size must be an integer >= 1, got 2.5"),
        ("data.batch_size=true", "data.batch_size must be an integer >= 1, got True"),
        ("data.batch_size=0", "data.batch_size must be an integer >= 1, got 0"),
        ("data.root=null", "data.root must be a dataset folder, got None"),
        ("data.num_workers=-1", "data.num_workers must be an integer >= 0, got -1"),
        ("data.val_fraction=1.0", "data.val_fraction must be a finite number >= 0.0 and < 1.0, got 1.0"),
        ("data.val_fraction=abc", "data.val_fraction must be a finite number >= 0.0 and < 1.0, got 'abc'"),
    ],
)
def test_bad_training_data_values_name_the_key(override: str, message: str, tmp_path: Path):
    cfg = compose_config("train", ["data=lerobot", override], output_dir=tmp_path)
    err = _instantiate_error(cfg.data)
    assert isinstance(err, ValueError) and str(err) == message


def test_bad_synthetic_data_values_name_the_key(tmp_path: Path):
    cfg = compose_config("train", ["data=synthetic", "data.batch_size=abc"], output_dir=tmp_path)
    assert str(_instantiate_error(cfg.data)) == "data.batch_size must be an integer >= 1, got 'abc'"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("n_envs=0", "n_envs must be an integer >= 1, got 0"),
        ("n_envs=abc", "n_envs must be an integer >= 1, got 'abc'"),
        ("n_envs=1.5", "n_envs must be an integer >= 1, got 1.5"),
        ("videos_per_setting=-1", "videos_per_setting must be an integer >= 0, got -1"),
        ("seed_offset=0.5", "seed_offset must be an integer >= 0, got 0.5"),
        ("suite.episodes_per_setting=0", "suite.episodes_per_setting must be an integer >= 1, got 0"),
        ("n_action_steps=0", "n_action_steps must be an integer >= 1, got 0"),
        ("cfg_scale=abc", "cfg_scale must be a finite number, got 'abc'"),
    ],
)
def test_bad_evaluation_values_name_the_key_before_loading(override: str, message: str, tmp_path: Path):
    """``n_envs=0`` used to become 1 silently; checked before the (here missing) checkpoint is read."""
    from upp.eval.run import evaluate

    cfg = compose_config("eval", ["checkpoint=/no/such.ckpt", override], output_dir=tmp_path)
    with pytest.raises(ValueError) as info:
        evaluate(cfg)
    assert str(info.value) == message


def test_env_prompt_noise_px_takes_a_number_and_names_itself_otherwise(tmp_path: Path):
    cfg = compose_config("eval", ["checkpoint=x", "env.prompt.noise_px=4"], output_dir=tmp_path)
    assert instantiate(cfg.env).prompt.noise_px == 4.0
    # The structured config (upp.structured) types the key: Hydra refuses a list at composition.
    with pytest.raises(Exception, match=r"env\.prompt\.noise_px=\[4,4\]"):
        compose_config("eval", ["checkpoint=x", "env.prompt.noise_px=[4,4]"], output_dir=tmp_path)
    # The dataclass's own check still names the key for values built in code.
    from upp.sim.config import PromptSamplerConfig

    with pytest.raises(
        ValueError, match=r"^env\.prompt\.noise_px must be a finite number >= 0\.0, got \[4, 4\]$"
    ):
        PromptSamplerConfig(noise_px=[4, 4])


@pytest.mark.parametrize("workers", ["1.5", "abc", "-1"])
def test_bad_collection_workers_name_the_key(workers: str, tmp_path: Path):
    from upp.collect.collect import collect

    cfg = compose_config(
        "collect", [f"output_dir={tmp_path / 'ds'}", f"workers={workers}"], output_dir=tmp_path
    )
    with pytest.raises(ValueError, match=r"^workers must be an integer >= 0, got "):
        collect(cfg)
    assert not (tmp_path / "ds").exists()


def test_env_and_guard_yaml_hold_only_overrides_of_their_dataclasses(tmp_path: Path):
    """One source of truth: the structured configs carry the dataclass defaults, so the composed
    default env is EnvConfig() field for field (the YAML once drifted to a 30 s grouping bound)."""
    from upp.runtime.guard import GuardConfig
    from upp.sim.config import EnvConfig

    cfg = compose_config("eval", ["checkpoint=x"], output_dir=tmp_path)
    assert instantiate(cfg.env) == EnvConfig()
    assert instantiate(cfg.guard) == GuardConfig()
    assert instantiate(cfg.env).max_ticks_for("grouping") == 2 * EnvConfig().max_ticks


def test_every_env_field_is_overridable_and_typed(tmp_path: Path):
    cfg = compose_config(
        "eval", ["checkpoint=x", "env.time_limit_s=12.5", "env.table_camera.fx_px=600"], output_dir=tmp_path
    )
    env = instantiate(cfg.env)
    assert env.time_limit_s == 12.5 and env.table_camera.fx_px == 600.0
    with pytest.raises(Exception, match=r"env\.time_limit_s=abc") as err:
        compose_config("eval", ["checkpoint=x", "env.time_limit_s=abc"], output_dir=tmp_path)
    assert "could not be converted to Float" in str(err.value.__cause__)
