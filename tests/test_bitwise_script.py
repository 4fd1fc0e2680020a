"""benchmarks/bitwise.py: its comparison and its table of runs (no training here)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from benchmarks import bitwise


def _state() -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    return {
        "torso.weight": torch.randn(4, 3),
        "torso.bias": torch.zeros(4),
        "steps": torch.ones(()),
    }


def test_equal_state_dicts_are_identical() -> None:
    a = _state()
    b = {k: v.clone() for k, v in a.items()}
    diff = bitwise.compare_leaves(a, b)
    assert diff.differing == ()
    assert diff.tensors == 3
    assert diff.max_diff == 0.0


def test_one_element_differing_is_reported_with_its_max_diff() -> None:
    a, b = _state(), _state()
    b["torso.weight"][2, 1] += 0.5
    diff = bitwise.compare_leaves({"state_dict": a}, {"state_dict": b})
    assert diff.differing == ("/state_dict/torso.weight",)
    assert diff.tensors == 3
    assert diff.max_diff == pytest.approx(0.5, abs=1e-6)


def test_tensor_diff_is_bitwise() -> None:
    nan = torch.tensor([math.nan, 1.0])
    assert bitwise.tensor_diff(nan, nan.clone()) == 0.0  # same bits, though nan != nan
    assert bitwise.tensor_diff(torch.tensor([0.0]), torch.tensor([-0.0])) > 0  # torch.equal: same
    assert bitwise.tensor_diff(torch.zeros(2), torch.zeros(2, dtype=torch.float64)) == math.inf
    assert bitwise.tensor_diff(torch.zeros(2), torch.zeros(3)) == math.inf
    assert bitwise.tensor_diff(torch.tensor([True]), torch.tensor([False])) == 1.0


def test_plain_values_missing_keys_and_clock_times() -> None:
    a = {"num_updates": 10, "rng": {"state": 123}, "train_seconds": 1.5, "w": torch.ones(2)}
    b = {"num_updates": 10, "rng": {"state": 124}, "train_seconds": 9.0}
    diff = bitwise.compare_leaves(a, b)
    assert diff.differing == ("/w", "/rng/state")  # tensors first; the clock time is skipped
    assert diff.max_diff == math.inf and diff.tensors == 1 and diff.plain == 2


def _run_dir(path: Path, state: dict[str, torch.Tensor], returns: list[float]) -> Path:
    (path / "checkpoints").mkdir(parents=True)
    meta = json.dumps({"config": {"seed": 0}})
    torch.save({"state_dict": state, "meta": meta}, path / "model.pt")
    torch.save({"agent": {"target_network": state}}, path / "checkpoints" / "ckpt-2000.pt")
    rows = [f"{i},{r},{0.1 * (i + 1) + len(str(path))}" for i, r in enumerate(returns)]
    (path / "episodes.csv").write_text("\n".join(["episode,episode_return,wall_time", *rows]))
    return path


def test_compare_runs_reads_the_files_and_ignores_wall_time(tmp_path: Path) -> None:
    a = _run_dir(tmp_path / "a", _state(), [10.0, 20.0])
    b = _run_dir(tmp_path / "bb", _state(), [10.0, 20.0])
    same = bitwise.compare_runs(a, b)
    assert same["identical"] and same["first_difference"] == ""
    assert (same["model_tensors"], same["checkpoint_tensors"], same["episodes"]) == (3, 3, 2)
    changed = _state()
    changed["torso.bias"][0] = 0.25
    c = _run_dir(tmp_path / "c", changed, [10.0, 21.0])
    other = bitwise.compare_runs(a, c)
    assert not other["identical"] and not other["episodes_identical"]
    assert other["max_abs_diff"] == 0.25 and other["checkpoint_max_abs_diff"] == 0.25
    assert other["first_difference"] == "model.pt/state_dict/torso.bias (+2 more)"


def test_the_run_table_covers_the_seven_runs() -> None:
    runs = bitwise.RUNS
    assert len(runs) == 7
    presets = {preset for preset, _ in runs.values()}
    assert {"dueling-ddqn", "ddqn", "rainbow", "iqn", "pqn"} <= presets
    sets = {name: set(extra) for name, (_, extra) in runs.items()}
    per = [n for n, s in sets.items() if {"replay.sampler=prioritized", "train.num_envs=2"} <= s]
    assert per and runs[per[0]][0] == "ddqn"
    assert any(p.endswith("-failure") or any("partitions" in x for x in e)
               for p, e in runs.values())  # fmt: skip
    assert any({"distributed.actors=2", "distributed.backend=sync"} <= s for s in sets.values())
    args = bitwise.run_args("pqn", 2000, Path("D"))
    assert args[:4] == ["train", "CartPole-v1", "--preset", "pqn"]
    assert "eval.every_steps=0" in args and "torch_threads=1" in args and "2000" in args


def test_write_results(tmp_path: Path) -> None:
    row = {k: 0 for k in bitwise.COLUMNS} | {"run": "x", "args": "train a|b", "identical": True}
    row |= {"episodes_identical": False, "seconds": "1 / 1", "first_difference": ""}
    row |= {"max_abs_diff": 0.0, "checkpoint_max_abs_diff": math.inf}
    md = bitwise.write_results([row], {"tree": "t", "commit": "c"}, tmp_path, "bitwise-c")
    text = md.read_text()
    assert "| x | `train a\\|b` | 0 | 0 | 0 | 0 | **no** | yes | 0 | inf | - | 1 / 1 |" in text
    assert (tmp_path / "bitwise-c.csv").read_text().splitlines()[0].startswith("run,args,")


def test_the_presets_exist() -> None:
    """The presets named in the table, as the CLI lists them (the interface the runs use)."""
    done = subprocess.run([sys.executable, "-m", "dqnlib", "presets", "CartPole-v1"],
                          capture_output=True, text=True, timeout=120, check=True)  # fmt: skip
    listed = set(done.stdout.split())
    assert {preset for preset, _ in bitwise.RUNS.values()} <= listed


def test_describe_hashes_the_trees_dqnlib(tmp_path: Path) -> None:
    (tmp_path / "dqnlib" / "__pycache__").mkdir(parents=True)
    (tmp_path / "dqnlib" / "a.py").write_text("x = 1\n")
    before = bitwise.describe(tmp_path, tmp_path)
    assert before.startswith("not a git work tree; dqnlib/ files sha256 ")
    (tmp_path / "dqnlib" / "__pycache__" / "a.pyc").write_bytes(b"\0")
    assert bitwise.describe(tmp_path, tmp_path) == before
    (tmp_path / "dqnlib" / "a.py").write_text("x = 2\n")
    assert bitwise.describe(tmp_path, tmp_path) != before


def test_a_0_2_0_checkpoint_is_read_in_the_0_3_0_layout():
    single = {
        "version": "0.2.0", "agent": 1, "replay": 2, "collector": 3,
        "state": {"step": 5, "next_update_step": 7}, "callbacks": [], "logger": None,
    }  # fmt: skip
    assert bitwise.layout_0_3(single) == {
        "version": "0.3.0", "agent": 1, "replay": 2, "source": 3, "distributed": False,
        "schedule": {"next_update_step": 7}, "state": {"step": 5}, "callbacks": [],
        "logger": None,
    }  # fmt: skip
    dist = {"version": "0.2.0", "distributed": True, "learner": 1, "shards": 2, "actors": 3,
            "progress": 4, "state": {"step": 5, "next_update_step": 7}}  # fmt: skip
    assert bitwise.layout_0_3(dist) == {
        "version": "0.3.0", "distributed": True, "agent": None, "replay": None,
        "schedule": None, "source": {"learner": 1, "shards": 2, "actors": 3, "progress": 4},
        "state": {"step": 5},
    }  # fmt: skip
    newer = {"version": "0.3.0", "source": 1}
    assert bitwise.layout_0_3(newer) is newer


def test_a_record_the_tree_adds_is_no_difference_but_one_it_drops_is():
    tree = {"meta": {"needs_imports": ["rules"], "config": {"seed": 0}}}
    commit = {"meta": {"config": {"seed": 0}}}
    assert bitwise.compare_leaves(tree, commit).differing == ()
    assert bitwise.compare_leaves(commit, tree).differing == ("/meta/needs_imports/0",)


def test_an_added_path_with_a_wildcard_covers_every_index_and_no_other_key():
    parts = [{"share": 0.1, "dataset": None}, {"share": 0.2, "dataset": None}]
    tree = {"meta": {"config": {"replay": {"partitions": parts}}}}
    commit = {"meta": {"config": {"replay": {"partitions": [{"share": 0.1}, {"share": 0.2}]}}}}
    assert bitwise.compare_leaves(tree, commit).differing == ()
    parts[1]["route"] = "none"  # not under an added path: a difference
    assert bitwise.compare_leaves(tree, commit).differing == (
        "/meta/config/replay/partitions/1/route",
    )


def test_a_0_2_0_rollout_run_has_no_schedule_state():
    pqn = {
        "version": "0.2.0", "agent": 1, "replay": 2, "collector": 3,
        "state": {"next_update_step": 7}, "extra": {"config": {"learner": {"name": "rollout"}}},
    }  # fmt: skip
    assert bitwise.layout_0_3(pqn)["schedule"] == {}


def test_a_config_key_0_3_moved_is_compared_at_its_new_place():
    tree = {"meta": {"config": {"returns": {"gamma": 0.99}, "train": {"batch_size": 64}}}}
    commit = {"meta": {"config": {"agent": {"gamma": 0.99}, "replay": {"batch_size": 64}}}}
    assert bitwise.compare_leaves(tree, commit).differing == ()
    commit["meta"]["config"]["agent"]["gamma"] = 0.9
    assert bitwise.compare_leaves(tree, commit).differing == ("/meta/config/returns/gamma",)
