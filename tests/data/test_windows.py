"""Training windows: edge padding, goals, splits, task filtering, statistics, the frame cache."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.data.conftest import HW, LEROBOT_FIXTURE, make_episode, write_dataset
from tests.hydra_utils import compose_config
from upp import keys
from upp.data.cache import FrameCache
from upp.data.datamodule import PushDataModule
from upp.data.reader import LeRobotReader
from upp.data.windows import collate_batch, episode_table, gather_frames, split_episodes
from upp.data.writer import LeRobotWriter
from upp.prompt import TASKS, Prompt
from upp.train import train

T_OBS, T_PRED = 3, 5


def datamodule(root: Path, tmp_path: Path, **kwargs) -> PushDataModule:
    args = dict(
        val_fraction=0.0,
        batch_size=4,
        num_workers=0,
        n_obs_steps=T_OBS,
        horizon=T_PRED,
        image_height=HW[0],
        image_width=HW[1],
        cache_root=tmp_path / "cache",
    )
    dm = PushDataModule(root, **{**args, **kwargs})
    dm.setup("fit")
    return dm


def test_windows_pad_by_repeating_the_edge_frames(dataset, episodes, tmp_path):
    dm = datamodule(dataset, tmp_path)
    ds = dm.train_set
    assert len(ds) == sum(ep.length for ep in episodes)
    first = 0
    for ep in episodes:
        n = ep.length
        for t in (0, 1, n - 2, n - 1):
            s = ds[first + t]
            obs_t = np.clip(np.arange(t - T_OBS + 1, t + 1), 0, n - 1)
            act_t = np.arange(t, t + T_PRED)
            np.testing.assert_array_equal(s[keys.STATE].numpy(), ep.data[keys.STATE][obs_t])
            np.testing.assert_array_equal(s[keys.ENV_STATE].numpy(), ep.data[keys.ENV_STATE][obs_t])
            np.testing.assert_array_equal(s[keys.ENV_STATE_START].numpy(), ep.data[keys.ENV_STATE][0])
            np.testing.assert_array_equal(
                s[keys.ACTION].numpy(), ep.data[keys.ACTION][np.minimum(act_t, n - 1)]
            )
            np.testing.assert_array_equal(s[keys.ACTION_IS_PAD].numpy(), act_t >= n)
            cache = ds.frames[keys.IMAGE_TABLE]
            np.testing.assert_array_equal(s[keys.IMAGE_TABLE].numpy(), cache[first + obs_t])
            np.testing.assert_array_equal(
                s[keys.IMAGE_WRIST].numpy(), ds.frames[keys.IMAGE_WRIST][first + obs_t]
            )
            np.testing.assert_array_equal(s[keys.GOAL_IMAGE].numpy(), cache[first + n - 1])
            assert int(s[keys.TASK_INDEX]) == TASKS.index(ep.task)
        first += n


def test_batches_have_the_keys_and_shapes_of_upp_keys(dataset, tmp_path):
    dm = datamodule(dataset, tmp_path, val_fraction=0.2, batch_size=6)
    batch = next(iter(dm.train_dataloader()))
    h, w = HW
    expected = {
        keys.IMAGE_TABLE: ((6, T_OBS, 3, h, w), torch.uint8),
        keys.IMAGE_WRIST: ((6, T_OBS, 3, h, w), torch.uint8),
        keys.STATE: ((6, T_OBS, 7), torch.float32),
        keys.ENV_STATE: ((6, T_OBS, keys.ENV_STATE_DIM), torch.float32),
        keys.ENV_STATE_START: ((6, keys.ENV_STATE_DIM), torch.float32),
        keys.GOAL: ((6, 8), torch.float32),
        keys.GOAL_IMAGE: ((6, 3, h, w), torch.uint8),
        keys.ACTION: ((6, T_PRED, 7), torch.float32),
        keys.ACTION_IS_PAD: ((6, T_PRED), torch.bool),
        keys.TASK_INDEX: ((6,), torch.int64),
    }
    assert set(batch) == set(expected)
    for k, (shape, dtype) in expected.items():
        assert tuple(batch[k].shape) == shape and batch[k].dtype == dtype, k
    assert next(iter(dm.val_dataloader()))[keys.ACTION].shape[1:] == (T_PRED, 7)


def test_cached_frames_are_the_decoded_videos(dataset, episodes, tmp_path):
    reader = LeRobotReader(dataset)
    cache = FrameCache.build_or_load(reader, keys.IMAGE_TABLE, *HW, tmp_path / "c")
    assert cache.shape == (reader.num_frames, 3, *HW)
    original = np.concatenate([ep.data[keys.IMAGE_TABLE] for ep in episodes]).transpose(0, 3, 1, 2)
    assert np.abs(cache[:].astype(int) - original).mean() < 3.0
    small = FrameCache.build_or_load(reader, keys.IMAGE_TABLE, HW[0] // 2, HW[1] // 2, tmp_path / "c")
    assert small.shape == (reader.num_frames, 3, HW[0] // 2, HW[1] // 2)
    clone = pickle.loads(pickle.dumps(cache))  # DataLoader workers receive it by path
    np.testing.assert_array_equal(clone[[3, 1]], cache[[3, 1]])


def test_cache_is_reused_and_rebuilt_when_the_dataset_changes(dataset, tmp_path):
    path = FrameCache.build_or_load(LeRobotReader(dataset), keys.IMAGE_WRIST, *HW, tmp_path / "c").path
    mtime = path.stat().st_mtime_ns
    FrameCache.build_or_load(LeRobotReader(dataset), keys.IMAGE_WRIST, *HW, tmp_path / "c")
    assert path.stat().st_mtime_ns == mtime  # up to date: not decoded again
    with LeRobotWriter(dataset) as writer:
        writer.add_episode(make_episode(40, 4))
    reader = LeRobotReader(dataset)
    rebuilt = FrameCache.build_or_load(reader, keys.IMAGE_WRIST, *HW, tmp_path / "c")
    assert rebuilt.shape[0] == reader.num_frames and path.stat().st_mtime_ns != mtime


def test_goal_vector_follows_the_prompt_to_the_training_resolution(dataset, episodes, tmp_path):
    """Training at half the width: pixels are rescaled, so the normalized goal keeps u1 / (W, H),
    and a singulation direction turns as the image is squeezed."""
    dm = datamodule(dataset, tmp_path, image_height=HW[0], image_width=HW[1] // 2)
    table = dm.train_set.table
    for e, ep in enumerate(episodes):
        u = ep.data[keys.PROMPT][0]
        prompt = Prompt(ep.task, (u[0], u[1]), (u[2], u[3]), (HW[1], HW[0]))
        expected = prompt.resized((HW[1] // 2, HW[0])).goal_vector()
        np.testing.assert_allclose(table.goals[e], expected, rtol=1e-6)
        np.testing.assert_allclose(table.goals[e][4:6], [u[0] / HW[1], u[1] / HW[0]], rtol=1e-6)
        if ep.task == "singulation":  # (7, -3) px becomes (3.5, -3): a different unit vector
            np.testing.assert_allclose(
                table.goals[e][6:8], np.array([3.5, -3.0]) / np.hypot(3.5, 3.0), rtol=1e-5
            )


def test_split_is_by_episode_disjoint_seeded_and_stratified():
    tasks = [TASKS[i % 3] for i in range(30)]
    eps = np.arange(30)
    train, val = split_episodes(eps, tasks, 0.2, seed=0)
    assert set(train) | set(val) == set(eps) and not set(train) & set(val)
    assert sorted(tasks[e] for e in val) == sorted(TASKS * 2)  # 2 of the 10 of each skill
    again, _ = split_episodes(eps, tasks, 0.2, seed=0)
    other, _ = split_episodes(eps, tasks, 0.2, seed=1)
    np.testing.assert_array_equal(train, again)
    assert not np.array_equal(train, other)
    with pytest.raises(ValueError, match="val_fraction"):
        split_episodes(eps, tasks, 1.0, seed=0)


def test_train_and_val_windows_come_from_disjoint_episodes(tmp_path):
    root = write_dataset(tmp_path / "ds", [make_episode(s, 4 + s % 3) for s in range(9)])
    dm = datamodule(root, tmp_path, val_fraction=0.34)
    train_eps, val_eps = set(dm.train_set.episodes), set(dm.val_set.episodes)
    assert train_eps and val_eps and not train_eps & val_eps
    assert len(val_eps) == 3  # one per skill
    val_states = torch.cat([b[keys.STATE][:, -1, 0] for b in dm.val_dataloader()])
    assert set((val_states.numpy() // 100).astype(int)) == val_eps  # state[0] = 100 * seed + t


def test_task_filtering_and_stats_on_the_train_split_only(dataset, episodes, tmp_path):
    dm = datamodule(dataset, tmp_path, tasks=["grouping"])
    kept = [e for e, ep in enumerate(episodes) if ep.task == "grouping"]
    assert list(dm.train_set.episodes) == kept
    assert all(
        int(dm.train_set[i][keys.TASK_INDEX]) == TASKS.index("grouping") for i in range(len(dm.train_set))
    )
    action = np.concatenate([episodes[e].data[keys.ACTION] for e in kept]).astype(np.float64)
    st = dm.stats[keys.ACTION]
    np.testing.assert_allclose(st["min"], action.min(0), rtol=1e-6)
    np.testing.assert_allclose(st["max"], action.max(0), rtol=1e-6)
    np.testing.assert_allclose(st["mean"], action.mean(0), rtol=1e-6)
    np.testing.assert_allclose(st["std"], action.std(0), rtol=1e-5)
    with pytest.raises(ValueError, match="task must be one of"):
        PushDataModule(dataset, tasks=["pushing"])


def test_relative_action_stats_cover_every_unpadded_window_step(dataset, episodes, tmp_path):
    dm = datamodule(dataset, tmp_path)
    rel = []  # brute force: a_{t+k} - q_t (positions) for every t, k < T_PRED with t + k in the episode
    for ep in episodes:
        a, q = ep.data[keys.ACTION].astype(np.float64), ep.data[keys.STATE].astype(np.float64)
        for t in range(len(a)):
            for k in range(min(T_PRED, len(a) - t)):
                rel.append(np.r_[a[t + k, :3] - q[t, :3], a[t + k, 3:]])
    rel = np.array(rel)
    st = dm.stats[keys.ACTION_RELATIVE]
    np.testing.assert_allclose(st["min"], rel.min(0), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(st["max"], rel.max(0), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(st["mean"], rel.mean(0), rtol=1e-5, atol=1e-6)


def test_extra_roots_concatenate_windows_and_pool_stats(dataset, episodes, tmp_path):
    extra_eps = [make_episode(s, n) for s, n in [(10, 8), (11, 6), (12, 4)]]
    extra = write_dataset(tmp_path / "extra", extra_eps)
    dm = datamodule(dataset, tmp_path, extra_roots=[extra])
    everything = [*episodes, *extra_eps]
    assert len(dm.train_set) == sum(ep.length for ep in everything)
    first_extra = sum(ep.length for ep in episodes)
    np.testing.assert_array_equal(  # the extra dataset's windows follow the first one's
        dm.train_set[first_extra][keys.STATE].numpy(), extra_eps[0].data[keys.STATE][[0] * T_OBS]
    )
    action = np.concatenate([ep.data[keys.ACTION] for ep in everything]).astype(np.float64)
    st = dm.stats[keys.ACTION]
    np.testing.assert_allclose(st["min"], action.min(0), rtol=1e-6)
    np.testing.assert_allclose(st["max"], action.max(0), rtol=1e-6)
    np.testing.assert_allclose(st["mean"], action.mean(0), rtol=1e-6)
    split = datamodule(dataset, tmp_path, extra_roots=[extra], val_fraction=0.34)
    assert len(split.train_set) + len(split.val_set) == len(dm.train_set)
    with pytest.raises(ValueError, match="distinct"):
        PushDataModule(dataset, extra_roots=[dataset])
    with pytest.raises(TypeError, match="list of dataset folders"):
        PushDataModule(dataset, extra_roots=str(extra))
    with pytest.raises(ValueError, match="no episodes of tasks"):
        datamodule(
            dataset,
            tmp_path,
            extra_roots=[write_dataset(tmp_path / "g", [make_episode(20, 5, "grouping")])],
            tasks=["singulation"],
        )


def test_trains_on_a_dataset_written_by_lerobot(tmp_path):
    dm = datamodule(LEROBOT_FIXTURE, tmp_path, image_height=24, image_width=32)
    batch = next(iter(dm.train_dataloader()))
    assert batch[keys.IMAGE_TABLE].shape == (4, T_OBS, 3, 24, 32)
    table = episode_table(
        LeRobotReader(LEROBOT_FIXTURE), np.array([[10, 20, 30, 40]] * 22, np.float32), (24, 32)
    )
    np.testing.assert_allclose(table.goals[0][4:], [10 / 64, 20 / 48, 30 / 64, 40 / 48], rtol=1e-6)


def assert_same_batch(batch: dict[str, torch.Tensor], expected: dict[str, torch.Tensor]) -> None:
    assert set(batch) == set(expected)
    for key in batch:
        assert isinstance(batch[key], torch.Tensor), key
        torch.testing.assert_close(batch[key], expected[key], rtol=0, atol=0)


def test_worker_batches_equal_in_process_batches(dataset, tmp_path):
    """Batches built in a DataLoader worker (shared-memory outputs) hold the same values."""
    dm = datamodule(dataset, tmp_path, batch_size=5)
    ds = dm.train_set
    loader = torch.utils.data.DataLoader(
        ds, batch_size=5, num_workers=1, collate_fn=collate_batch, multiprocessing_context="fork"
    )
    for k, batch in enumerate(loader):
        expected = ds.__getitems__(list(range(5 * k, min(5 * k + 5, len(ds)))))
        assert set(batch) == set(expected)
        for key in batch:
            torch.testing.assert_close(batch[key], expected[key], rtol=0, atol=0)
        if k == 2:
            break


def test_batches_are_never_overwritten_while_referenced(dataset, tmp_path):
    """Every batch is new memory: a held batch and a view into a dropped one keep their values
    while more batches of the same shape are made."""
    ds = datamodule(dataset, tmp_path).train_set
    first = ds.__getitems__([0, 1, 2])
    kept_view = first[keys.IMAGE_WRIST][1]  # a view outlives its batch
    snapshot = kept_view.clone()
    held = ds.__getitems__([3, 4, 5])
    held_snapshot = {k: v.clone() for k, v in held.items()}
    del first
    for k in range(10):
        ds.__getitems__([10 + k, 20 + k, 30 + k])
    torch.testing.assert_close(kept_view, snapshot, rtol=0, atol=0)
    assert_same_batch(held, held_snapshot)


def test_frames_are_gathered_into_shared_memory_only_for_workers(dataset, tmp_path):
    ds = datamodule(dataset, tmp_path).train_set
    assert not ds.__getitems__([0, 1])[keys.IMAGE_TABLE].is_shared()  # the main process
    assert not ds[0][keys.IMAGE_TABLE].is_shared()
    cache, rows = ds.frames[keys.IMAGE_TABLE], np.array([3, 1, 2, 0])
    frames = gather_frames(cache, rows, (2, 2), shared=True)  # what a worker's batch holds
    assert frames.is_shared() and frames.shape == (2, 2, 3, *HW)
    np.testing.assert_array_equal(frames.numpy().reshape(4, 3, *HW), cache[rows])


def loader_batches(dm: PushDataModule, epochs: int):
    """(batch, the in-process batch of the same indices) for ``epochs`` passes over the training
    loader (each pass is the loader's next epoch, with its own order: upp.data.sampler)."""
    loader = dm.train_dataloader()
    b = loader.batch_size
    for _ in range(epochs):
        order = None
        for k, batch in enumerate(loader):
            if order is None:  # the epoch is planned when its first batch is requested
                order = list(loader.sampler)
            yield batch, dm.train_set.__getitems__(order[b * k : b * (k + 1)])


@pytest.mark.parametrize("num_workers", [1, 2])
def test_datamodule_worker_batches_stay_exact_over_epochs(dataset, tmp_path, num_workers):
    """Persistent workers, three epochs: every batch holds the values of the same indices read in
    the main process."""
    dm = datamodule(dataset, tmp_path, batch_size=5, num_workers=num_workers)
    loader = dm.train_dataloader()
    assert loader.persistent_workers
    n = 0
    for batch, expected in loader_batches(dm, epochs=3):
        assert_same_batch(batch, expected)
        n += 1
    assert n == 30


def test_worker_batches_are_never_overwritten_while_referenced(dataset, tmp_path):
    """A consumer that keeps a whole epoch of batches and a view into one batch, while the worker
    goes on for two more epochs."""
    dm = datamodule(dataset, tmp_path, batch_size=5, num_workers=1)
    kept = list(loader_batches(dm, epochs=1))
    view = kept[3][0][keys.IMAGE_TABLE][1]  # a view outlives its batch
    view_expected = kept[3][1][keys.IMAGE_TABLE][1].clone()
    del kept[3]
    for batch, expected in loader_batches(dm, epochs=2):
        assert_same_batch(batch, expected)
    for batch, expected in kept:
        assert_same_batch(batch, expected)
    torch.testing.assert_close(view, view_expected, rtol=0, atol=0)


def test_non_persistent_workers_give_exact_batches_every_epoch(dataset, tmp_path):
    """A plain DataLoader over the dataset, a new worker every epoch."""
    ds = datamodule(dataset, tmp_path).train_set
    loader = torch.utils.data.DataLoader(ds, batch_size=5, num_workers=1, collate_fn=collate_batch)
    for _ in range(3):
        for k, batch in enumerate(loader):
            assert_same_batch(batch, ds.__getitems__(list(range(5 * k, 5 * k + 5))))


def test_lightning_trains_on_worker_batches(tmp_path):
    """A fit and a validation pass with two persistent workers (train and val loaders each)."""
    overrides = ["experiment=tiny", "trainer.enable_progress_bar=false", "debug=fdr", "data=lerobot"]
    overrides += [f"data.root={LEROBOT_FIXTURE}", f"data.cache_root={tmp_path / 'cache'}"]
    overrides += ["data.num_workers=2", "data.batch_size=4", "data.val_fraction=0.3"]
    metrics = train(compose_config("train", overrides, output_dir=tmp_path))
    assert metrics["global_step"] == 1
    assert np.isfinite(metrics["train/loss"]) and np.isfinite(metrics["val/loss"])
