"""Training on the picking env: the start-mode preset routes each start to its memory, and the
benchmark and the Dueling DDQN example run end to end on a tiny budget (no learning asserted)."""

import csv
import dataclasses
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("dqnlib.envs.pick")

from benchmarks import picking
from dqnlib.builders import build_agent, build_collector
from dqnlib.envs.pick import START_MODES, PickEnv
from dqnlib.export import load_torchscript
from dqnlib.training.callbacks import Callback
from dqnlib.training.trainer import Trainer


class _Episodes(Callback):
    def __init__(self) -> None:
        self.records = []

    def on_episode_end(self, trainer, episode):
        self.records.append(episode)


def test_startmodes_preset_fills_one_memory_per_start_mode():
    config = picking.make_config(
        "dueling-ddqn-startmodes", 230, 0, ["train.learning_starts=100", "train.train_every=8"]
    )
    env = gym.vector.SyncVectorEnv(
        [lambda: PickEnv(max_episode_steps=20)], autoreset_mode=gym.vector.AutoresetMode.DISABLED
    )
    agent = build_agent(config, env.single_observation_space, env.single_action_space)
    episodes = _Episodes()
    collector = build_collector(dataclasses.replace(config, seed=3), env, agent, agent.replay)
    trainer = Trainer(agent, collector, config.train, callbacks=[episodes])
    trainer.run()
    env.close()
    fill = agent.replay.fill_levels()
    assert set(fill) == {"main", "above", "in_grasp"}
    finished = {m: sum(r.length for r in episodes.records if r.key == m) for m in START_MODES}
    assert all(finished[m] > 0 for m in START_MODES)  # every start mode was drawn
    # A finished episode is flushed whole; the running one holds back n_step - 1 transitions.
    running = int(trainer.collector.episode_length[0]) - (config.returns.n_step - 1)
    current = trainer.collector.keys[0]
    for mode, part in (("far", "main"), ("above", "above"), ("in_grasp", "in_grasp")):
        assert fill[part] == finished[mode] + (max(running, 0) if mode == current else 0)


def test_benchmark_writes_success_per_start_mode_csv_plot_and_model(tmp_path):
    picking.main(
        ["--steps", "200", "--seeds", "0", "--eval-every", "100", "--eval-episodes", "1",
         "--episode-steps", "30",
         "--tag", "t", "--out", str(tmp_path), "--export-dir", str(tmp_path),
         "--set", "train.learning_starts=100", "train.train_every=4",
         "--task", "reward_scale=0.01"]
    )  # fmt: skip
    with (tmp_path / "picking_t.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["step"], r["start_mode"]) for r in rows] == [
        (str(s), m) for s in (100, 200) for m in START_MODES
    ]
    assert all(r["success"] in ("0.0", "1.0") for r in rows)
    assert (tmp_path / "picking_t.png").stat().st_size > 5_000
    record = json.loads((tmp_path / "picking_t.json").read_text())
    assert record["config_first_seed"]["replay"]["main_key"] == "far"
    _, meta = load_torchscript(tmp_path / "picking_t_seed0.pt")
    assert meta["step"] == 200 and meta["n_actions"] == 11


def test_dueling_ddqn_example_exports_a_network_the_exported_example_plays(tmp_path):
    out = tmp_path / "q.pt"
    result = subprocess.run(
        [sys.executable, "examples/pick_dueling_ddqn.py", "--steps", "150",
         "--learning-starts", "50", "--eval-episodes", "1", "--export", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert [line.split(":")[0] for line in result.stdout.splitlines()[:3]] == [
        f"greedy success from {m}" for m in START_MODES
    ]
    module, _ = load_torchscript(out)
    obs = np.stack([PickEnv().reset(seed=s)[0] for s in range(3)])
    assert module(torch.as_tensor(obs)).shape == (3, 11)
    played = subprocess.run(
        [sys.executable, "examples/pick_exported.py", "--model", str(out), "--episodes", "1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert played.returncode == 0, played.stderr
    assert [
        line.rsplit(":", 1)[1].strip() in ("0/1", "1/1") for line in played.stdout.splitlines()
    ] == [True] * 3
