"""The distributed run's pieces that need no Ray: lz4 blocks, where a local Ray's files go,
throughput rows, and blocks that end at an episode's end."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dqnlib.distributed import DistributedConfig, Progress, build_sync_run
from dqnlib.distributed.packing import Packed, choose_codec, pack, unpack, wire_bytes
from dqnlib.distributed.ray_session import SOCKET_PATH_LIMIT, choose_temp_dir, fits_socket_limit
from dqnlib.distributed.throughput import ThroughputLog
from dqnlib.presets import resolve_config


def frames(count: int) -> np.ndarray:
    """MinAtar-like frames: mostly zeros, a few lit cells."""
    rng = np.random.default_rng(0)
    out = np.zeros((count, 4, 84, 84), dtype=np.uint8)
    out[:, :, 40:44, rng.integers(0, 80, count)] = 255
    return out


def test_lz4_packs_pixel_arrays_and_gives_back_the_same_arrays():
    pytest.importorskip("lz4")
    transitions = {
        "obs": frames(32),
        "next_obs": frames(32),
        "reward": np.arange(32, dtype=np.float32),
    }
    packed = pack(transitions, "lz4-uint8")
    assert isinstance(packed["obs"], Packed) and isinstance(packed["next_obs"], Packed)
    assert packed["reward"] is transitions["reward"]  # small and float: as it is
    assert wire_bytes(packed) < wire_bytes(transitions) / 20
    back = unpack(packed)
    for key, array in transitions.items():
        assert back[key].dtype == array.dtype
        np.testing.assert_array_equal(back[key], array)


def test_auto_compresses_only_uint8_and_lz4_compresses_any_large_array():
    pytest.importorskip("lz4")
    floats = {"obs": np.zeros((64, 100), dtype=np.float32)}  # 25.6 kB of float
    assert choose_codec("auto") == "lz4-uint8" and choose_codec("none") == "none"
    assert not isinstance(pack(floats, "lz4-uint8")["obs"], Packed)
    assert isinstance(pack(floats, "lz4")["obs"], Packed)
    assert pack(floats, "none")["obs"] is floats["obs"]
    with pytest.raises(ValueError, match=r"distributed\.compress"):
        choose_codec("zstd")


def test_a_local_rays_files_go_to_the_run_dir_or_a_short_temp_path(tmp_path, monkeypatch):
    short = Path("/tmp/r")
    assert choose_temp_dir(short) == (short.resolve() / "ray", False)
    deep = tmp_path / ("d" * 60) / "run"
    assert not fits_socket_limit(deep / "ray")
    chosen, ours = choose_temp_dir(deep)
    try:
        assert ours and chosen.is_dir() and fits_socket_limit(chosen)
        assert len(str(chosen)) + 66 <= SOCKET_PATH_LIMIT
    finally:
        chosen.rmdir()
    monkeypatch.setenv("TMPDIR", str(deep))  # nowhere short to fall back to
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    deep.mkdir(parents=True)
    with pytest.raises(RuntimeError, match="set TMPDIR"):
        choose_temp_dir(deep)


class FakeRun:
    def __init__(self) -> None:
        self.progress = Progress(blocks=[0, 0], actor_steps=[0, 0])

    def shard_sizes(self) -> list[int]:
        return [self.progress.env_steps]

    def in_flight(self) -> list[int]:
        return [1, 0]


def test_throughput_rows_are_the_rates_since_the_last_row():
    clock = iter([100.0, 102.0, 103.0])
    run, log = FakeRun(), ThroughputLog(every_s=2.0, clock=lambda: next(clock))
    log.start(run)  # t = 100
    p = run.progress
    p.env_steps, p.updates, p.actor_steps, p.blocks = 500, 300, [300, 200], [6, 4]
    p.weight_lag_sum, p.weight_lag_max = 50, 9
    rows = log.rows(run)  # t = 102: due
    learner, actor0, actor1, shard0 = rows
    assert learner["source"] == "learner" and learner["seconds"] == 2.0
    assert learner["env_steps_per_s"] == 250 and learner["updates_per_s"] == 150
    assert learner["weight_lag_mean"] == 5 and learner["weight_lag_max"] == 9
    assert learner["in_flight"] == 1 and learner["transitions"] == 500
    assert (actor0["env_steps_per_s"], actor1["env_steps_per_s"]) == (150, 100)
    assert shard0["transitions"] == 500 and shard0["env_steps"] is None
    assert log.rows(run) == []  # t = 103: one second since the last row, not due
    assert ThroughputLog(0, clock=lambda: 1e9).rows(run, final=True) == []


def test_a_block_ends_at_an_episodes_end_when_asked():
    config = resolve_config("CartPole-v1", "ddqn", seed=0)
    run = build_sync_run(config, DistributedConfig(actors=1, send_block=100))
    actor = run.actors[0]
    for _ in range(15):
        block = actor.collect(until_episode_end=True)
        ended = block.transitions["discount"][-1] == 0 or bool(block.episodes)
        assert len(block) >= 100 or (block.episodes and ended), dataclasses.asdict(block)
        assert len(block.episodes) <= 1  # one env: at most the episode that ended it
    assert sum(len(actor.collect().episodes) > 1 for _ in range(5)) > 0  # 100 steps hold more


def test_a_restarted_shard_ignores_priorities_computed_on_its_earlier_life():
    from dqnlib.distributed.layout import Layout
    from dqnlib.distributed.ray_parts import ShardProcess

    config = resolve_config(
        "CartPole-v1",
        "ddqn",
        seed=0,
        overrides=["replay.sampler=prioritized", "distributed.actors=1"],
    )
    layout = Layout.of(config)
    run = build_sync_run(config)
    shard = ShardProcess(lambda: layout.replay(0))
    size, generation = shard.add(run.actors[0].collect())
    batch, drawn_from = shard.sample(8, 0)
    assert drawn_from == generation and size == len(shard.shard)
    sampler = shard.shard.replay.sampler
    rows = np.unique(batch.indices)
    before = sampler.priorities(rows).copy()
    shard.update_priorities(rows, np.full(len(rows), 50.0), "an earlier life")
    np.testing.assert_array_equal(sampler.priorities(rows), before)  # ignored
    shard.update_priorities(rows[:1], np.full(1, 50.0), generation)
    changed = sampler.priorities(rows) != before
    assert changed[0] and not changed[1:].any()


def test_actors_act_on_the_cpu_and_get_cpu_copies_of_the_learners_weights():
    from dqnlib.distributed.actor import actor_config

    config = resolve_config("CartPole-v1", "ddqn", seed=0, overrides=["distributed.actors=1"])
    config.device = "cuda"  # the learner's device; never the actors'
    assert actor_config(config, 0, 0.4).device == "cpu" and config.device == "cuda"
    run = build_sync_run(resolve_config("CartPole-v1", "ddqn", seed=0),
                         DistributedConfig(actors=1))  # fmt: skip
    weights = run.learner.weights()
    live = run.learner.agent.q_network.state_dict()
    for name, tensor in weights["q_network"].items():
        assert tensor.device.type == "cpu" and tensor.data_ptr() != live[name].data_ptr()
