"""Episodes cut into sequences: windows, burn-in, padding at episode ends, n-step targets
inside a sequence (terminated vs truncated), sampling and checkpoints."""

import numpy as np
import pytest

from dqnlib.replay import PrioritizedSampler
from dqnlib.replay.sequence_replay import SequenceReplay
from dqnlib.replay.sequences import (
    R2D2_LAYOUT,
    SequenceCutter,
    SequenceLayout,
    default_layout,
    sequence_targets,
)


def steps(env, first, count, *, terminal_at=None, episode_start_at=None):
    """One-step transitions of one env: obs = [step], action = step, reward = step + 1,
    state = [step, -step]."""
    index = np.arange(first, first + count)
    terminated = index == terminal_at
    start = index == (first if episode_start_at is None else episode_start_at)
    return {
        "obs": index[:, None].astype(np.float32),
        "action": index.copy(),
        "reward": (index + 1).astype(np.float64),
        "discount": np.where(terminated, 0.0, 0.5),
        "next_obs": (index[:, None] + 1).astype(np.float32),
        "terminated": terminated,
        "env_id": np.full(count, env),
        "episode_start": start,
        "state": np.stack([index, -index], axis=1).astype(np.float32),
    }


def test_n_step_targets_inside_a_sequence_by_hand():
    reward, discount, boot = sequence_targets(np.array([1.0, 2.0, 3.0]), True, 2, 0.5)
    assert reward.tolist() == [1 + 0.5 * 2, 2 + 0.5 * 3, 3]
    assert discount.tolist() == [0.25, 0.0, 0.0]  # the sums reaching the terminal step stop
    assert boot.tolist() == [2, 3, 3]
    reward, discount, boot = sequence_targets(np.array([1.0, 2.0, 3.0]), False, 2, 0.5)
    assert discount.tolist() == [0.25, 0.25, 0.5]  # truncated or cut: bootstrap from slot 3
    assert boot.tolist() == [2, 3, 3]


def test_windows_overlap_and_carry_their_burn_in():
    cutter = SequenceCutter(SequenceLayout(3, overlap=1, burn_in=2), n_step=1, gamma=0.5)
    out = cutter.add(steps(0, 0, 7, terminal_at=6))
    # windows start at 0, 2, 4 (stride 2); one at 6 would hold nothing new
    assert [s["burn"] for s in out] == [0, 2, 2]
    assert [np.concatenate(s["obs"]).tolist() for s in out] == [
        [0, 1, 2, 3],
        [0, 1, 2, 3, 4, 5],
        [2, 3, 4, 5, 6, 7],
    ]
    assert [s["state"].tolist() for s in out] == [[0, 0], [0, 0], [2, -2]]  # first step's
    assert out[0]["discount"].tolist() == [0.5, 0.5, 0.5]
    assert out[2]["discount"].tolist() == [0.5] * 4 + [0.0]  # the episode terminated at 6


def test_an_episode_end_pads_the_last_sequence_and_truncation_bootstraps():
    replay = SequenceReplay(4, SequenceLayout(3, 0, burn_in=1), (1,), np.float32, gamma=0.5)
    assert len(replay.extend(steps(0, 0, 4))) == 1  # window 0..2 full
    # the next episode's first step closes the truncated one: window 3..3 with step 2 burnt in
    slots = replay.extend(steps(0, 10, 1))
    assert len(slots) == 1
    s = replay.storage.get(slots)
    assert s["obs"][0, :, 0].tolist() == [2, 3, 4, 0, 0]  # step 2, step 3, final obs, padding
    assert s["mask"][0].tolist() == [False, True, False, False]
    assert s["reward"][0, 1] == 4 and s["discount"][0, 1] == 0.5  # truncated: not terminal
    assert s["bootstrap"][0, 1] == 2
    assert s["state"][0].tolist() == [2, -2]


def test_n_step_targets_of_a_stored_sequence_stop_at_the_terminal_step():
    replay = SequenceReplay(4, SequenceLayout(5), (1,), np.float32, n_step=3, gamma=0.5)
    slots = replay.extend(steps(0, 0, 4, terminal_at=3))
    s = replay.storage.get(slots)
    assert s["reward"][0, :4].tolist() == [1 + 1 + 0.75, 2 + 1.5 + 1, 3 + 2, 4]
    assert s["discount"][0, :4].tolist() == [0.125, 0.0, 0.0, 0.0]
    assert s["bootstrap"][0, :5].tolist() == [3, 4, 4, 4, 4]
    assert s["mask"][0].tolist() == [True] * 4 + [False]


def test_envs_are_cut_apart():
    cutter = SequenceCutter(SequenceLayout(2), n_step=1, gamma=0.9)
    a, b = steps(0, 0, 2), steps(1, 100, 2)
    mixed = {k: np.stack([a[k], b[k]], axis=1).reshape(4, *a[k].shape[1:]) for k in a}
    out = cutter.add(mixed)
    assert [np.concatenate(s["obs"]).tolist() for s in out] == [[0, 1, 2], [100, 101, 102]]


def test_sampling_gives_a_time_axis_and_priorities_per_sequence():
    sampler = PrioritizedSampler(alpha=1.0, seed=0)
    replay = SequenceReplay(8, SequenceLayout(2, 0, 1), (1,), np.float32, sampler=sampler)
    replay.extend(steps(0, 0, 8))
    batch = replay.sample(16)
    assert batch.obs.shape == (16, 4, 1) and batch.action.shape == (16, 3)
    assert batch.mask.shape == (16, 3) and batch.state.shape == (16, 2)
    assert batch.next_obs is batch.obs and batch.extras["bootstrap"].shape == (16, 3)
    replay.update_priorities(np.arange(len(replay)), np.array([0.0, 0.0, 50.0, 0.0]))
    picked = replay.sample(200).indices
    assert np.mean(picked == 2) > 0.9


def test_a_restored_replay_goes_on_as_the_uninterrupted_one():
    layout = SequenceLayout(3, 1, 2)
    full = SequenceReplay(10, layout, (1,), np.float32, seed=0)
    full.extend(steps(0, 0, 5))
    part = SequenceReplay(10, layout, (1,), np.float32, seed=0)
    part.extend(steps(0, 0, 5))
    restored = SequenceReplay(10, layout, (1,), np.float32, seed=0)
    restored.load_state_dict(part.state_dict())
    for replay in (full, restored):
        replay.extend(steps(0, 5, 4, terminal_at=8))
    for name, value in full.storage.arrays.items():
        assert np.array_equal(restored.storage.arrays[name], value), name
    assert np.array_equal(full.sample(5).indices, restored.sample(5).indices)


def test_bad_input_is_named():
    replay = SequenceReplay(2, SequenceLayout(2), (1,), np.float32)
    with pytest.raises(ValueError, match="holds no sequence yet"):
        replay.sample(1)
    plain = steps(0, 0, 2)
    del plain["state"]
    with pytest.raises(ValueError, match="recurrent state"):
        replay.extend(plain)
    with pytest.raises(ValueError, match="overlap"):
        SequenceLayout(4, overlap=4)


@pytest.mark.parametrize(
    ("limit", "given", "expected"),
    [
        (5, {}, (5, 0, 0)),  # short episodes: whole episodes
        (80, {}, (80, 0, 0)),
        (500, {}, (80, 40, 40)),  # R2D2's
        (None, {}, (80, 40, 40)),
        (500, {"length": 20}, (20, 10, 10)),  # capped at half a given length
        (500, {"length": 20, "burn_in": 0}, (20, 10, 0)),
    ],
)
def test_default_layouts(limit, given, expected):
    layout = default_layout(limit, **given)
    assert (layout.length, layout.overlap, layout.burn_in) == expected
    assert R2D2_LAYOUT.steps == 120


def partitioned(share=2):
    from dqnlib.replay import Partition, route_flag, route_terminated
    from dqnlib.replay.sequence_partitions import PartitionedSequenceReplay

    main = SequenceReplay(10, SequenceLayout(2, 0, 1), (1,), np.float32, seed=0)
    parts = [
        Partition("failure", 4, share, route=route_terminated),
        Partition("marked", 4, 1, route=route_flag("marked")),
    ]
    return PartitionedSequenceReplay(main, parts, seed=1)


def test_a_sequence_goes_to_the_partition_its_trained_steps_route_to():
    replay = partitioned()
    episode = steps(0, 0, 4, terminal_at=3)
    episode["marked"] = np.array([False, True, False, False])  # step 1: in the first window
    slots = replay.extend(episode)
    assert replay.fill_levels() == {"main": 0, "failure": 1, "marked": 1}
    assert slots.tolist() == [10 + 4 + 0, 10 + 0]  # global: marked's offset 14, failure's 10
    later = steps(0, 10, 4, terminal_at=None, episode_start_at=10)
    later["marked"] = np.array([False, True, False, False])  # step 11: trained in window
    replay.extend(later)  # 10-11, only burnt in by window 12-13
    assert replay.fill_levels() == {"main": 1, "failure": 1, "marked": 2}


def test_every_batch_takes_each_partitions_share():
    replay = partitioned(share=2)
    for first in range(0, 40, 4):  # ten episodes of 4 steps, each ending in a failure
        episode = steps(0, first, 4, terminal_at=first + 3, episode_start_at=first)
        episode["marked"] = np.zeros(4, dtype=bool)
        replay.extend(episode)
    batch = replay.sample(8)
    assert np.bincount(batch.partition, minlength=3).tolist() == [6, 2, 0]
    assert np.all(batch.indices[batch.partition == 1] >= 10)
    replay.update_priorities(batch.indices, np.ones(8))  # reaches every part's sampler


def test_an_empty_main_lends_its_share_to_the_partitions():
    replay = partitioned(share=1)
    episode = steps(0, 0, 2, terminal_at=1)  # one sequence, a failure
    episode["marked"] = np.zeros(2, dtype=bool)
    replay.extend(episode)
    batch = replay.sample(5)
    assert batch.partition.tolist() == [1] * 5
