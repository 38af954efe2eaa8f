import numpy as np
import pytest
import torch

from upp import keys
from upp.eval.agent import PolicyAgent


def _obs(n: int, tick: int) -> dict[str, np.ndarray]:
    state = np.zeros((n, 7), dtype=np.float32)
    state[:, 0] = tick
    state[:, 1] = np.arange(n)
    return {
        keys.IMAGE_TABLE: np.full((n, 4, 6, 3), tick, dtype=np.uint8),
        keys.IMAGE_WRIST: np.zeros((n, 4, 6, 3), dtype=np.uint8),
        keys.STATE: state,
    }


class Recorder:
    """A chunk predictor whose k-th action of a chunk encodes (call number, window, k)."""

    def __init__(self, horizon: int = 5) -> None:
        self.calls: list[dict[str, torch.Tensor]] = []
        self.horizon = horizon

    def __call__(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        self.calls.append(batch)
        b = batch[keys.STATE].shape[0]
        out = torch.zeros(b, self.horizon, 7)
        out[:, :, 0] = len(self.calls)
        out[:, :, 1] = batch[keys.STATE][:, -1, 0, None]  # tick of the newest observation
        out[:, :, 2] = torch.arange(self.horizon, dtype=torch.float32)
        return out


def test_queue_refills_every_n_action_steps_and_history_pads_first_frame():
    rec = Recorder()
    agent = PolicyAgent(rec, n_envs=2, n_obs_steps=2, n_action_steps=3)
    for s in range(2):
        agent.reset(s, {keys.GOAL: np.eye(8, dtype=np.float32)[s]})
    actions = [agent.act(_obs(2, t)) for t in range(7)]
    assert len(rec.calls) == 3  # ticks 0, 3, 6
    first = rec.calls[0]
    assert first[keys.IMAGE_TABLE].shape == (2, 2, 3, 4, 6) and first[keys.IMAGE_TABLE].dtype == torch.uint8
    torch.testing.assert_close(first[keys.STATE][:, 0], first[keys.STATE][:, 1])  # padded with o_0
    torch.testing.assert_close(rec.calls[1][keys.STATE][0, :, 0], torch.tensor([2.0, 3.0]))
    torch.testing.assert_close(first[keys.GOAL], torch.eye(8)[:2])
    np.testing.assert_array_equal([a[0, 2] for a in actions], [0, 1, 2, 0, 1, 2, 0])  # k within chunk
    np.testing.assert_array_equal([a[0, 1] for a in actions], [0, 0, 0, 3, 3, 3, 6])


def test_slots_restart_independently():
    rec = Recorder()
    agent = PolicyAgent(rec, n_envs=2, n_obs_steps=2, n_action_steps=3)
    for s in range(2):
        agent.reset(s, {keys.GOAL: np.zeros(8, dtype=np.float32)})
    agent.act(_obs(2, 0))
    agent.reset(1, {keys.GOAL: np.ones(8, dtype=np.float32)})
    a = agent.act(_obs(2, 1), active=np.array([True, True]))
    assert rec.calls[-1][keys.STATE].shape[0] == 1  # only slot 1 needed a new chunk
    torch.testing.assert_close(rec.calls[-1][keys.GOAL], torch.ones(1, 8))
    assert a[0, 2] == 1 and a[1, 2] == 0
    b = agent.act(_obs(2, 2), active=np.array([False, True]))
    assert np.isnan(b[0]).all() and not np.isnan(b[1]).any()


def test_bad_chunk_shape_is_reported():
    agent = PolicyAgent(lambda batch: torch.zeros(1, 2, 7), n_envs=1, n_obs_steps=1, n_action_steps=4)
    agent.reset(0, {keys.GOAL: np.zeros(8, dtype=np.float32)})
    with pytest.raises(ValueError, match="expected"):
        agent.act(_obs(1, 0))
