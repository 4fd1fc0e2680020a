"""Offline-to-online: a dataset loaded as a partition of the partitioned memory keeps its
transitions apart, with its share of every batch, while the agent collects into main."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("minari")

from offline_helpers import cartpole_dataset

from dqnlib import build_trainer
from dqnlib.config import ConfigError, config_from_dict
from dqnlib.offline.dataset import load_dataset


@pytest.fixture(autouse=True)
def _datasets_here(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))


def demos_config(**partition):
    return config_from_dict(
        {
            "env_id": "CartPole-v1",
            "network": {"hidden_sizes": [32]},
            "train": {"total_steps": 300, "learning_starts": 100, "batch_size": 32},
            "eval": {"every_steps": 0},
            "early_stop": {"source": "train"},
            "replay": {"partitions": [{"name": "demos", "route": "none", **partition}]},
        }
    )


def test_a_dataset_partition_holds_the_dataset_and_its_share_of_every_batch(tmp_path):
    cartpole_dataset("test/weak-v0", 8, 0.7)
    transitions = load_dataset("test/weak-v0").transitions
    config = demos_config(dataset="test/weak-v0", share=8, capacity=1)
    trainer = build_trainer(config, tmp_path / "run", progress=False)
    assert trainer.config.replay.partitions[0].capacity == transitions  # the record says
    replay = trainer.replay
    assert replay.fill_levels() == {"main": 0, "demos": transitions}
    trainer.run()
    levels = replay.fill_levels()
    assert levels["demos"] == transitions and levels["main"] == 300  # nothing online went there
    batch = replay.sample(32)
    assert np.sum(batch.partition == 1) == 8 and np.sum(batch.partition == 0) == 24


def test_a_dataset_partition_takes_no_route_and_no_actors():
    with pytest.raises(ConfigError, match=r"replay.partitions\[0\].route must be 'none'"):
        config_from_dict({"replay": {"partitions": [{"name": "demos", "dataset": "test/weak-v0"}]}})
    with pytest.raises(ConfigError, match="one-process runs"):
        config_from_dict(
            {
                "distributed": {"actors": 2},
                "replay": {"partitions": [{"name": "d", "dataset": "x/y-v0", "route": "none"}]},
            }
        )


def test_the_offline_to_online_preset_is_the_env_preset_with_the_dataset_as_a_partition():
    from dqnlib.presets import resolve_config
    from dqnlib.presets.offline import resolve_offline_config

    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", "offline-to-online", seed=3, steps=7000,
        overrides=["replay.capacity=1234"],
    )  # fmt: skip
    online = resolve_config("CartPole-v1", None, seed=3, steps=7000)
    assert config.offline.dataset is None  # an online run: the env is stepped
    assert (config.network, config.agent, config.train) == (
        online.network, online.agent, online.train,
    )  # fmt: skip
    assert config.replay.capacity == 1234
    [partition] = config.replay.partitions
    assert (partition.dataset, partition.share, partition.route.name) == (
        "test/weak-v0",
        16,
        "none",
    )
