"""The distributed run's parts on the synchronous backend: per-actor epsilons, worker-side
priorities, partition routing on the actor, sharded sampling and priority routing, rate
control and weight publication."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from learning_seeds import seed

from dqnlib.builders import build_agent
from dqnlib.distributed import (
    ApeXActor,
    DistributedConfig,
    RateControl,
    actor_epsilons,
    build_sync_run,
)
from dqnlib.envs.make import make_env
from dqnlib.evaluation import evaluate
from dqnlib.presets import resolve_config
from dqnlib.replay.batch import Batch

SMALL = ["network.hidden_sizes=[32]", "train.learning_starts=100", "returns.n_step=1"]


def _config(*overrides: str, preset: str = "ddqn"):
    return resolve_config("CartPole-v1", preset, seed=0, overrides=[*SMALL, *overrides])


def test_actor_epsilons_follow_ape_x():
    assert actor_epsilons(1) == [0.4]
    assert actor_epsilons(3) == pytest.approx([0.4, 0.4**4.5, 0.4**8])
    assert actor_epsilons(8)[7] == pytest.approx(0.4**8)
    assert DistributedConfig(actors=2, epsilon_base=0.5, epsilon_alpha=1).epsilons() == [0.5, 0.25]
    with pytest.raises(ValueError, match=r"distributed\.shards"):
        DistributedConfig(shards=0).validate()


def test_an_actor_acts_with_its_own_epsilon_and_env_stream():
    actor = ApeXActor(_config(), 1, 0.25, num_envs=2, block_size=10, env_offset=2)
    assert actor.agent.epsilon(0) == actor.agent.epsilon(10**6) == 0.25
    block = actor.collect()
    assert len(block) >= 10 and block.actor == 1 and block.env_steps >= 5
    assert set(np.unique(block.transitions["env_id"])) <= {2, 3}
    assert block.priorities is None and block.parts is None  # uniform, unpartitioned


def test_worker_side_priorities_are_the_learners_td_errors_for_the_same_weights():
    config = _config('replay.sampler="prioritized"')
    actor = ApeXActor(config, 0, 0.4, block_size=40, prioritized=True)
    env = make_env("CartPole-v1")
    learner = build_agent(config, env.observation_space, env.action_space, needs_replay=False)
    with torch.no_grad():  # a target network that differs from the online one
        for p in learner.target_network.parameters():
            p.mul_(0.5)
    actor.set_weights(
        {
            "q_network": learner.q_network.state_dict(),
            "target_network": learner.target_network.state_dict(),
        },
        version=7,
    )
    block = actor.collect()
    t = block.transitions
    batch = Batch(
        t["obs"],
        t["action"],
        t["reward"],
        t["discount"],
        t["next_obs"],
        np.ones(len(block), dtype=np.float32),
        np.arange(len(block)),
    )
    np.testing.assert_allclose(block.priorities, learner.priorities(batch), rtol=1e-6)
    assert block.weights_version == 7 and (block.priorities > 0).all()


def test_partitions_are_routed_on_the_actor_and_stored_there():
    run = build_sync_run(_config(preset="ddqn-failure"), DistributedConfig(actors=2, send_block=60))
    run.run(600)
    shard = run.shards[0]
    assert shard.fill_levels()["failure"] > 0 and run.progress.episodes > 0
    # exactly the terminated transitions of a block go to the failure partition
    actor = run.actors[0]
    block = actor.collect()
    terminal = block.transitions["terminated"]
    np.testing.assert_array_equal(block.parts, terminal.astype(np.int64))
    before = shard.fill_levels()
    shard.add(block)
    after = shard.fill_levels()
    assert after["failure"] - before["failure"] == min(
        int(terminal.sum()), 5_000 - before["failure"]
    )
    assert after["main"] - before["main"] == len(block) - int(terminal.sum())


def test_batches_come_from_the_shards_in_proportion_to_their_size():
    run = build_sync_run(_config(), DistributedConfig(actors=2, shards=2, send_block=50))
    run.shards[0].add(run.actors[0].collect())
    for _ in range(3):
        run.shards[1].add(run.actors[1].collect())
    sizes = np.array([len(s) for s in run.shards], dtype=float)
    counts = np.array([run.learner.split() for _ in range(2000)])
    assert (counts.sum(1) == run.learner.batch_size).all()
    np.testing.assert_allclose(
        counts.mean(0) / run.learner.batch_size, sizes / sizes.sum(), atol=0.01
    )


def test_priority_updates_go_back_to_the_shard_and_slot_they_came_from():
    config = _config('replay.sampler="prioritized"')
    run = build_sync_run(config, DistributedConfig(actors=2, shards=2, send_block=64))
    for actor in run.actors:
        run.shard_of(actor.actor).add(actor.collect())
    samplers = [s.replay.sampler for s in run.shards]
    before = [
        s.priorities(np.arange(len(shard))) for s, shard in zip(samplers, run.shards, strict=True)
    ]
    state = run.learner.rng.bit_generator.state
    counts = run.learner.split()
    run.learner.rng.bit_generator.state = state  # the update draws the same split
    saved = [s.state_dict() for s in samplers]  # the draws the update will make, seen first
    drawn = [
        s.sample(int(c)).indices if c else np.empty(0, dtype=np.int64)
        for s, c in zip(run.shards, counts, strict=True)
    ]
    for sampler, state in zip(samplers, saved, strict=True):
        sampler.load_state_dict(state)
    with torch.no_grad():  # the actors' priorities were the learner's TD errors: move them
        for p in run.learner.agent.q_network.parameters():
            p.add_(0.05)
    run.learner.update()
    for i, (sampler, shard) in enumerate(zip(samplers, run.shards, strict=True)):
        after = sampler.priorities(np.arange(len(shard)))
        changed = np.flatnonzero(~np.isclose(after, before[i]))
        assert set(changed) <= set(drawn[i].tolist())  # only the rows it sent
        assert len(changed) > 0 or counts[i] == 0


def test_rate_control_holds_the_ratio_both_ways():
    rate = RateControl(ratio=0.5, learning_starts=100, lead=50)
    assert not rate.learner_may_update(99, 0) and rate.actors_may_send(99, 0)
    assert rate.learner_may_update(120, 9) and not rate.learner_may_update(120, 10)
    # 10 updates cover 100 + 20 env steps: actors may run up to 50 ahead of that
    assert rate.actors_may_send(169, 10) and not rate.actors_may_send(170, 10)
    with pytest.raises(ValueError, match="ratio"):
        RateControl(ratio=0)


def test_a_sync_run_keeps_the_ratio_and_publishes_weights_every_period():
    settings = DistributedConfig(actors=2, send_block=20, weight_sync_period=25, replay_ratio=0.5)
    run = build_sync_run(_config(), settings)
    published = []
    original = run.publish

    def spy() -> None:
        published.append(run.learner.agent.num_updates)
        original()

    run.publish = spy
    progress = run.run(1500)
    assert progress.env_steps >= 1500
    expected = 0.5 * (progress.env_steps - 100)
    assert abs(progress.updates - expected) <= 1
    assert published == list(range(25, progress.updates + 1, 25))
    assert all(a.weights_version == published[-1] for a in run.actors)
    assert progress.weight_lag_max < 25 + 0.5 * 2 * 20 + 1
    assert 0 < progress.weight_lag_sum <= progress.weight_lag_max * sum(progress.blocks)
    assert sum(progress.actor_steps) == progress.env_steps and min(progress.blocks) > 0


def test_an_actor_resumes_exactly_from_its_state_at_an_episode_boundary():
    actor = ApeXActor(_config(), 0, 0.5, block_size=1)
    actor.collect()
    while not actor.at_episode_boundary:  # exact resume holds between episodes
        actor.collect()
    state = actor.state_dict()
    actor.block_size = 60
    first = actor.collect()
    again = ApeXActor(_config(), 0, 0.5, block_size=60)
    again.collect()  # its envs started, then the saved state replaces everything
    again.load_state_dict(state)
    second = again.collect()
    assert first.env_steps == second.env_steps and len(first.episodes) > 0
    for key in first.transitions:
        np.testing.assert_array_equal(first.transitions[key], second.transitions[key])


@pytest.mark.long
@pytest.mark.learning
def test_two_actors_and_a_shard_learn_cartpole_on_the_sync_backend():
    config = resolve_config("CartPole-v1", "ddqn", seed=seed(0))
    run = build_sync_run(config, DistributedConfig(actors=2, send_block=25))
    run.run(20_000)
    returns = evaluate(run.learner.agent.predict, make_env("CartPole-v1"), 10, seed=123)
    assert np.mean(returns) >= 475, returns


def _cli(*args: str) -> int:
    from dqnlib.cli import main

    return main([*args])


DISTRIBUTED = ["--set", "distributed.actors=2", "--set", "distributed.send_block=25",
               "--set", "eval.every_steps=500", "--set", "eval.episodes=2",
               "--set", "checkpoint.every_steps=500", "--no-progress"]  # fmt: skip


def test_dqnlib_train_runs_a_distributed_run_and_resumes_it(tmp_path):
    import json

    import pandas as pd

    run_dir = tmp_path / "run"
    assert _cli("train", "CartPole-v1", "--preset", "ddqn", "--steps", "1000",
                "--run-dir", str(run_dir), *DISTRIBUTED) == 0  # fmt: skip
    record = json.loads((run_dir / "config.json").read_text())
    assert record["distributed"]["actors"] == 2 and record["distributed"]["backend"] == "sync"
    episodes = pd.read_csv(run_dir / "episodes.csv")
    assert set(episodes["actor"]) == {0, 1} and (run_dir / "model.pt").is_file()
    assert len(pd.read_csv(run_dir / "eval.csv")) >= 2
    assert _cli("train", "--resume", str(run_dir), "--steps", "1600", "--no-progress") == 0
    episodes = pd.read_csv(run_dir / "episodes.csv")
    assert episodes["episode"].tolist() == list(range(len(episodes)))  # no row lost or twice
    assert episodes["step"].iloc[-1] >= 1600 and episodes["step"].is_monotonic_increasing


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--set", "train.num_envs=2"], "distributed.envs_per_actor"),
        (["--set", 'distributed.backend="mpi"'], "distributed.backend"),
        (["--set", 'distributed.address="auto"'], "distributed.address"),
        (["--set", 'distributed.compress="zstd"'], "distributed.compress"),
        (["--set", "distributed.actors=-1"], "distributed.actors"),
    ],
)
def test_a_distributed_run_refuses_what_it_cannot_do_in_one_line(tmp_path, capsys, extra,
                                                                message):  # fmt: skip
    code = _cli("train", "CartPole-v1", "--steps", "100", "--run-dir", str(tmp_path / "r"),
                *DISTRIBUTED, *extra)  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and len(err.splitlines()) == 1


def test_freezing_stops_the_learner_while_the_actors_keep_playing():
    from dqnlib import build_trainer

    config = _config("distributed.actors=2", "distributed.send_block=20",
                     "early_stop.threshold=15", "early_stop.source=\"train\"",
                     "early_stop.action=\"freeze\"", "eval.every_steps=0",
                     "train.total_steps=1200")  # fmt: skip
    trainer = build_trainer(config)
    state = trainer.run()
    assert not state.learning and state.step >= 1200
    frozen_at = trainer.agent.num_updates
    trainer.settings.total_steps = 1600
    trainer.run()
    assert trainer.agent.num_updates == frozen_at and trainer.state.step >= 1600


def _stacked_dict_weights(frame_storage: bool) -> list[torch.Tensor]:
    import space_envs  # noqa: F401  (registers dqnlib-test/StackedDict-v0)

    overrides = [*SMALL, f"replay.frame_storage={str(frame_storage).lower()}"]
    config = resolve_config("dqnlib-test/StackedDict-v0", "ddqn", seed=3, overrides=overrides)
    run = build_sync_run(config, DistributedConfig(actors=2, send_block=10))
    storage = type(run.shards[0].replay.storage).__name__
    assert storage == ("EntryFrameStorage" if frame_storage else "ArrayStorage")
    progress = run.run(600)
    assert progress.updates > 100 and min(progress.blocks) > 0
    return [p.detach().clone() for p in run.learner.agent.q_network.parameters()]


def test_a_dict_with_a_frame_stack_trains_the_same_with_frames_stored_once():
    # Two actors send Dict observations whose uint8 stack the shard keeps once per frame (each
    # (actor, env) its own frame stream): the learner must see exactly the batches it sees with
    # every stack stored whole, so its weights after the same updates are equal.
    once, whole = _stacked_dict_weights(True), _stacked_dict_weights(False)
    for a, b in zip(once, whole, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
