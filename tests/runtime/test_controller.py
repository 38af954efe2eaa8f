import itertools

import numpy as np
import pytest
import torch

from upp import keys
from upp.runtime.controller import RecedingHorizonController, env_tensor
from upp.runtime.guard import GuardConfig

OBS_KEYS = (keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE)


def _obs(n: int, tick: int) -> dict[str, torch.Tensor]:
    state = np.zeros((n, 7), dtype=np.float32)
    state[:, 0] = tick
    state[:, 1] = np.arange(n)
    obs = {
        keys.IMAGE_TABLE: np.full((n, 4, 6, 3), tick, dtype=np.uint8),
        keys.IMAGE_WRIST: np.zeros((n, 4, 6, 3), dtype=np.uint8),
        keys.STATE: state,
    }
    return {k: env_tensor(k, v) for k, v in obs.items()}


def _goal(g: np.ndarray) -> dict[str, torch.Tensor]:
    return {keys.GOAL: env_tensor(keys.GOAL, g)}


def controller(
    fn, n: int, t_obs: int, t_exec: int, horizon: int = 5, guard=None
) -> RecedingHorizonController:
    return RecedingHorizonController(fn, n, t_obs, t_exec, horizon, OBS_KEYS, guard=guard)


class Recorder:
    """A chunk predictor whose k-th action of a chunk encodes (call number, window, k)."""

    def __init__(self, horizon: int = 5) -> None:
        self.calls: list[dict[str, torch.Tensor]] = []
        self.noises: list[torch.Tensor] = []
        self.horizon = horizon

    def __call__(self, batch: dict[str, torch.Tensor], noise: torch.Tensor) -> torch.Tensor:
        assert noise.shape == (batch[keys.STATE].shape[0], self.horizon, 7)
        self.calls.append(batch)
        self.noises.append(noise)
        b = batch[keys.STATE].shape[0]
        out = torch.zeros(b, self.horizon, 7)
        out[:, :, 0] = len(self.calls)
        out[:, :, 1] = batch[keys.STATE][:, -1, 0, None]  # tick of the newest observation
        out[:, :, 2] = torch.arange(self.horizon, dtype=torch.float32)
        return out


def test_queue_refills_every_n_action_steps_and_history_pads_first_frame():
    rec = Recorder()
    agent = controller(rec, 2, 2, 3)
    for s in range(2):
        agent.reset(s, _goal(np.eye(8, dtype=np.float32)[s]))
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
    agent = controller(rec, 2, 2, 3)
    for s in range(2):
        agent.reset(s, _goal(np.zeros(8, dtype=np.float32)))
    agent.act(_obs(2, 0))
    agent.reset(1, _goal(np.ones(8, dtype=np.float32)))
    a = agent.act(_obs(2, 1), active=np.array([True, True]))
    assert rec.calls[-1][keys.STATE].shape[0] == 1  # only slot 1 needed a new chunk
    torch.testing.assert_close(rec.calls[-1][keys.GOAL], torch.ones(1, 8))
    assert a[0, 2] == 1 and a[1, 2] == 0
    b = agent.act(_obs(2, 2), active=np.array([False, True]))
    assert np.isnan(b[0]).all() and not np.isnan(b[1]).any()


def test_bad_chunk_shape_is_reported():
    agent = controller(lambda batch, noise: torch.zeros(1, 2, 7), 1, 1, 4)
    agent.reset(0, _goal(np.zeros(8, dtype=np.float32)))
    with pytest.raises(ValueError, match="expected"):
        agent.act(_obs(1, 0))


def test_a_seeded_slot_draws_the_same_noise_whatever_shares_its_batch():
    """Per-slot noise generators: an episode's chunks do not depend on the other slots."""
    alone, paired = Recorder(), Recorder()
    one = controller(alone, 1, 2, 3)
    one.reset(0, _goal(np.zeros(8, dtype=np.float32)), noise_seed=42)
    two = controller(paired, 2, 2, 3)
    two.reset(0, _goal(np.zeros(8, dtype=np.float32)), noise_seed=7)
    two.reset(1, _goal(np.zeros(8, dtype=np.float32)), noise_seed=42)
    for t in range(7):
        one.act({k: v[1:] for k, v in _obs(2, t).items()})
        two.act(_obs(2, t))
    assert len(alone.noises) == len(paired.noises) == 3
    for a, b in zip(alone.noises, paired.noises, strict=True):
        torch.testing.assert_close(a[0], b[1], rtol=0, atol=0)
        assert not torch.equal(b[0], b[1])


def test_every_action_leaves_through_the_guard():
    """A chunk of NaN, far-away and tilted poses reaches the caller finite, in the box, a bounded
    step from the previous command, tool down; every intervention is counted."""
    bad = torch.tensor(
        [
            [float("nan")] * 7,
            [1000.0, -1000.0, 5.0, 1.0, 0.0, 0.0, 0.0],
            [0.30, 0.00, 0.008, 0.9, 0.3, 0.0, 0.0],  # tilted 37 deg
            [0.31, 0.00, 0.008, 1.0, 0.0, 0.0, 0.0],
        ]
    )
    cfg = GuardConfig()
    agent = controller(lambda batch, noise: bad[None].clone(), 1, 1, 4, horizon=4, guard=cfg)
    agent.reset(0, _goal(np.zeros(8, dtype=np.float32)))
    start = np.array([0.30, 0.00, 0.008, 1.0, 0.0, 0.0, 0.0], dtype=np.float32)
    obs = {
        keys.IMAGE_TABLE: torch.zeros(1, 3, 4, 6, dtype=torch.uint8),
        keys.IMAGE_WRIST: torch.zeros(1, 3, 4, 6, dtype=torch.uint8),
    }
    out = []
    for _ in range(4):
        out.append(agent.act({**obs, keys.STATE: torch.from_numpy(start)[None]})[0].numpy())
    out = np.stack(out)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out[0], start, atol=1e-7)  # NaN: held at the measured pose
    assert cfg.workspace_x_m[0] <= out[1, 0] <= cfg.workspace_x_m[1] and out[1, 2] <= cfg.z_m[1]
    assert np.hypot(*(out[1, :2] - out[0, :2])) == pytest.approx(cfg.max_step_m)
    np.testing.assert_allclose(out[2, 4:6], 0.0)  # projected back to tool down
    np.testing.assert_array_equal(
        out[3], bad[3].numpy().astype(np.float64)
    )  # a safe pose goes through unchanged
    report = agent.guard_report(0)
    assert report["ticks"] == 4 and report["rejected_nonfinite"] == 1
    assert report["clipped_workspace"] == 1 and report["clipped_z"] == 1 and report["clipped_step"] >= 1
    assert report["projected_tilt"] == 1


class Modes:
    """A two-mode chunk predictor: the sign of a row's noise picks a direction, +x or -y, and the
    chunk walks 1 per step along it from the slot's state (what a policy that may push a block from
    two faces does)."""

    def __init__(self) -> None:
        self.rows: list[int] = []

    def __call__(self, batch: dict[str, torch.Tensor], noise: torch.Tensor) -> torch.Tensor:
        self.rows.append(noise.shape[0])
        start = batch[keys.STATE][:, -1]  # (B, 7)
        steps = torch.arange(1, noise.shape[1] + 1, dtype=torch.float32)[None, :, None]
        direction = torch.where(noise[:, :1, :1] > 0, torch.tensor([1.0, 0.0]), torch.tensor([0.0, -1.0]))
        chunk = start[:, None, :].repeat(1, noise.shape[1], 1)
        chunk[..., :2] = start[:, None, :2] + steps * direction
        return chunk


def _walk(candidates: int, ticks: int = 24) -> tuple[list[torch.Tensor], Modes]:
    fn = Modes()
    ctrl = RecedingHorizonController(fn, 1, 1, 2, 6, (keys.STATE,), candidates=candidates)
    ctrl.reset(0, {}, noise_seed=3)
    state = torch.zeros(1, 7)
    actions = []
    for _ in range(ticks):
        action = ctrl.act({keys.STATE: state})
        actions.append(action[0, :2].clone())
        state = action.float()  # the "robot" reaches each command
    return actions, fn


def test_coherent_candidates_keep_to_the_chosen_mode():
    one, fn1 = _walk(candidates=1)
    many, fn8 = _walk(candidates=8)
    assert fn1.rows == [1] * 12 and fn8.rows == [8] * 12  # the candidates share one call
    moves = lambda acts: {tuple((b - a).round().tolist()) for a, b in itertools.pairwise(acts)}  # noqa: E731
    # One draw per chunk switches between the two directions; the most coherent of 8 never does
    # after the first chunk (with 8 draws, both modes are on offer every time, seed 3).
    assert len(moves(one)) == 2
    assert len(moves(many)) == 1
    # The first chunk is the first candidate: the same actions as one draw with the same stream.
    torch.testing.assert_close(many[0], one[0])


def test_candidates_must_be_a_positive_integer():
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="candidates"):
            RecedingHorizonController(Modes(), 1, 1, 2, 6, (keys.STATE,), candidates=bad)


def test_episode_keys_hold_the_first_observation_until_the_next_reset():
    """``episode_keys``: every batch of an episode carries its first ENV_STATE, whatever the
    window holds now; a reset takes the next episode's first one; slots keep their own."""
    rec = Recorder()
    obs_keys = (keys.ENV_STATE, keys.STATE)
    agent = RecedingHorizonController(rec, 2, 2, 2, 5, obs_keys, episode_keys=(keys.ENV_STATE_START,))

    def obs(tick: int) -> dict[str, torch.Tensor]:
        o = _obs(2, tick)
        env = torch.zeros(2, keys.ENV_STATE_DIM)
        env[:, 0] = tick
        env[:, 1] = torch.arange(2)
        return {keys.ENV_STATE: env, keys.STATE: o[keys.STATE]}

    for s in range(2):
        agent.reset(s, _goal(np.zeros(8, dtype=np.float32)))
    for t in range(5):
        agent.act(obs(t))
    starts = [c[keys.ENV_STATE_START] for c in rec.calls]  # chunks at ticks 0, 2, 4
    assert len(starts) == 3 and all(s.shape == (2, keys.ENV_STATE_DIM) for s in starts)
    assert all(float(s[:, 0].abs().max()) == 0 for s in starts)  # tick 0's poses, not the window's
    assert rec.calls[-1][keys.ENV_STATE][0, -1, 0] == 4
    agent.reset(1, _goal(np.zeros(8, dtype=np.float32)))
    agent.act(obs(5))  # slot 1's new episode starts at tick 5; slot 0 has a queued action
    torch.testing.assert_close(rec.calls[-1][keys.ENV_STATE_START][:, :2], torch.tensor([[5.0, 1.0]]))
    agent.act(obs(6))  # slot 0 predicts (its queue ran out): still its tick-0 start
    torch.testing.assert_close(rec.calls[-1][keys.ENV_STATE_START][:, :2], torch.tensor([[0.0, 0.0]]))
    agent.act(obs(7))  # slot 1 again: its tick-5 start
    torch.testing.assert_close(rec.calls[-1][keys.ENV_STATE_START][:, :2], torch.tensor([[5.0, 1.0]]))


def test_unknown_episode_keys_are_refused():
    with pytest.raises(ValueError, match=r"episode key 'observation\.goal\.start' must be one of"):
        RecedingHorizonController(Recorder(), 1, 2, 2, 5, OBS_KEYS, episode_keys=("observation.goal.start",))
    with pytest.raises(ValueError, match="per-step source among the observation keys"):
        RecedingHorizonController(Recorder(), 1, 2, 2, 5, OBS_KEYS, episode_keys=(keys.ENV_STATE_START,))
