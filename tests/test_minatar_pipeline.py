"""Pixel envs end to end: replay storage choice, MinAtar and (when installed) ALE BeamRider
through dqnlib.builders and the CLI, and the one-line error for a missing extra."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dqnlib import build_trainer
from dqnlib.builders import build_replay
from dqnlib.cli import main
from dqnlib.config import ConfigError, config_from_dict
from dqnlib.presets import resolve_config
from dqnlib.replay import ArrayStorage, PartitionedReplay
from dqnlib.replay.frame_storage import FrameStorage

HAS_MINATAR = importlib.util.find_spec("minatar") is not None
HAS_ATARI = all(importlib.util.find_spec(m) is not None for m in ("ale_py", "cv2"))
DEATH = {"partitions": [{"name": "death", "capacity": 50, "share": 2, "route": "flag:life_lost"}]}


def replay_for(space: gym.spaces.Box, **replay: object) -> PartitionedReplay:
    config = config_from_dict({"replay": {"capacity": 100, **DEATH, **replay}})
    return build_replay(config, space)


@pytest.mark.parametrize(
    ("shape", "dtype", "setting", "expected"),
    [
        ((4, 84, 84), np.uint8, None, FrameStorage),  # Atari stack: auto on
        ((4, 84, 84, 3), np.uint8, None, FrameStorage),  # stack of colour frames
        ((10, 10, 6), np.bool_, None, ArrayStorage),  # MinAtar: one frame, HWC bool
        ((84, 84, 4), np.uint8, None, ArrayStorage),  # channels last: not a stack
        ((4, 84, 84), np.float32, None, ArrayStorage),  # not uint8
        ((4,), np.float32, None, ArrayStorage),
        ((4, 84, 84), np.uint8, False, ArrayStorage),
        ((10, 10, 6), np.uint8, True, FrameStorage),
    ],
)
def test_frame_storage_for_stacked_uint8_frames_in_every_part(
    shape: tuple[int, ...], dtype: type, setting: bool | None, expected: type
) -> None:
    high = 1 if dtype is np.bool_ else 255
    replay = replay_for(gym.spaces.Box(0, high, shape, dtype), frame_storage=setting)
    assert [type(s) for s in replay._storages] == [expected, expected]
    assert replay._storages[1].capacity == 50


def test_frame_storage_on_vectors_is_a_config_error_naming_the_key() -> None:
    with pytest.raises(ConfigError, match=r"replay\.frame_storage.*\(4,\)"):
        replay_for(gym.spaces.Box(0, 1, (4,), np.float32), frame_storage=True)


@pytest.mark.skipif(not HAS_MINATAR, reason="needs the minatar extra")
def test_minatar_deaths_reach_the_death_partition() -> None:
    config = resolve_config(
        "MinAtar/SpaceInvaders-v1",
        "dueling-ddqn-death",
        steps=600,
        overrides=["train.learning_starts=200", "eval.every_steps=0", "replay.capacity=1000"],
    )
    trainer = build_trainer(config, progress=False)
    state = trainer.run()
    replay = trainer.agent.replay
    levels = replay.fill_levels()
    # MinAtar has one life and no time limit: every finished episode ends in one death, and
    # with n_step=1 each death is one transition of the death partition.
    assert state.episodes >= 3
    assert levels["death"] == state.episodes
    assert levels["main"] + levels["death"] == 600
    deaths = replay._storages[1].get(np.arange(levels["death"]))
    assert np.all(deaths["discount"] == 0.0)
    assert trainer.agent.num_updates == 600 - 200 + 1


@pytest.mark.skipif(not HAS_MINATAR, reason="needs the minatar extra")
def test_cli_trains_minatar_with_the_death_preset(tmp_path: Path) -> None:
    run = tmp_path / "run"
    argv = ["train", "MinAtar/SpaceInvaders-v1", "--preset", "dueling-ddqn-death",
            "--steps", "300", "--run-dir", str(run), "--no-progress",
            "--set", "train.learning_starts=100", "--set", "eval.every_steps=0"]  # fmt: skip
    assert main(argv) == 0
    with (run / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(row["score"] != "" for row in rows)  # raw game score beside +1/-1
    assert (run / "model.pt").is_file()


def test_atari_without_its_extra_is_a_one_line_cli_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "ale_py", None)  # makes `import ale_py` fail
    code = main(["train", "ALE/BeamRider-v5", "--preset", "dueling-ddqn-death"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "dqnlib[atari]" in err


@pytest.mark.skipif(not HAS_ATARI, reason="needs the atari extra (ale-py, opencv)")
def test_beamrider_trains_through_the_full_pipeline() -> None:
    config = resolve_config(
        "ALE/BeamRider-v5",
        "dueling-ddqn-death",
        steps=300,
        overrides=["train.learning_starts=100", "eval.every_steps=0", "replay.capacity=1000"],
    )
    trainer = build_trainer(config, progress=False)
    assert trainer.env.single_observation_space.shape == (4, 84, 84)
    state = trainer.run()
    replay = trainer.agent.replay
    assert [type(s) for s in replay._storages] == [FrameStorage, FrameStorage]
    assert state.step == 300 and len(replay) == 300
    assert trainer.agent.num_updates == (300 - 100) // 4 + 1
    batch = replay.sample(32)
    assert batch.obs.dtype == np.uint8 and batch.obs.shape == (32, 4, 84, 84)
    assert replay.main.storage.nbytes() / len(replay) < 2 * 84 * 84  # frames kept ~once
