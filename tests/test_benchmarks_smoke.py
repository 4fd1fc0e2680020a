"""The benchmark harness runs on a tiny budget and reports what it could not run.

No timing is asserted anywhere: the numbers of the smoke suite mean nothing.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math

import pytest

from benchmarks.cli import main, select
from benchmarks.harness import (
    Comparison,
    Contender,
    Measurement,
    Skip,
    require,
    run_comparison,
)
from benchmarks.solve_protocol import EvalRecorder, solve_metrics

PEERS = {"sb3": "stable_baselines3", "tianshou": "tianshou", "torchrl": "torchrl"}


def _contender(name: str, values: list[float], calls: list[str]) -> Contender:
    def setup():
        def trial(round_index: int) -> Measurement:
            calls.append(name)
            return Measurement({"rate": values[round_index]})

        return trial

    return Contender(name, setup)


def test_rounds_interleave_contenders_and_ratios_are_paired():
    calls: list[str] = []
    comparison = Comparison(
        "toy",
        "",
        {"rate": "1/s"},
        [_contender("a", [10.0, 20.0, 30.0], calls), _contender("b", [5.0, 40.0, 10.0], calls)],
        reference="a",
    )
    result = run_comparison(comparison, rounds=3, log=lambda _: None)
    assert calls == ["a", "b", "a", "b", "a", "b"]
    a, b = result.contenders
    assert b.median("rate") == 10.0
    # per-round a/b = 2, 0.5, 3 -> median 2; medians 20 / 10 = 2 as well, by coincidence of data
    assert result.paired_ratio(b, "rate") == 2.0
    assert result.ratio_of_medians(b, "rate") == 2.0
    assert result.paired_ratio(a, "rate") == 1.0


def test_on_round_sees_each_finished_round_for_partial_files():
    seen: list[list[int]] = []
    comparison = Comparison(
        "toy", "", {"rate": "1/s"},
        [_contender("a", [1.0, 2.0, 3.0], []), _contender("b", [4.0, 5.0, 6.0], [])], "a",
    )  # fmt: skip
    run_comparison(
        comparison, rounds=3, log=lambda _: None,
        on_round=lambda so_far: seen.append([len(r.values["rate"]) for r in so_far.contenders]),
    )  # fmt: skip
    assert seen == [[1, 1], [2, 2], [3, 3]]


def test_a_contenders_denormal_flushing_does_not_leak_into_the_next_trial():
    import torch

    def flushing():
        def trial(_: int) -> Measurement:
            torch.set_flush_denormal(True)
            return Measurement({"flushed": float((torch.tensor([1e-30]) * 1e-10).item() == 0)})

        return trial

    def observing():
        def trial(_: int) -> Measurement:
            return Measurement({"flushed": float((torch.tensor([1e-30]) * 1e-10).item() == 0)})

        return trial

    comparison = Comparison(
        "toy", "", {"flushed": ""}, [Contender("a", flushing), Contender("b", observing)], "a"
    )
    try:
        result = run_comparison(comparison, rounds=2, log=lambda _: None)
    finally:
        torch.set_flush_denormal(False)
    assert result.contenders[0].values["flushed"] == [1.0, 1.0]
    assert result.contenders[1].values["flushed"] == [0.0, 0.0]


def test_skip_and_failure_are_recorded_not_raised():
    def skipped():
        raise Skip("not here")

    def broken():
        def trial(_: int) -> Measurement:
            raise RuntimeError("boom")

        return trial

    calls: list[str] = []
    comparison = Comparison(
        "toy",
        "",
        {},
        [
            Contender("skipped", skipped),
            Contender("broken", broken),
            _contender("ok", [1.0, 2.0], calls),
        ],
        reference="skipped",
    )
    result = run_comparison(comparison, rounds=2, log=lambda _: None)
    status = {c.name: (c.status, c.reason) for c in result.contenders}
    assert status["skipped"] == ("skipped", "not here")
    assert status["broken"] == ("error", "RuntimeError: boom")
    assert status["ok"] == ("ok", "")
    assert calls == ["ok", "ok"]
    assert result.reference().name == "ok"  # the declared reference did not run


def test_require_names_the_missing_module():
    with pytest.raises(Skip, match="no_such_module_xyz not importable"):
        require("no_such_module_xyz")


def test_rounds_must_be_positive():
    with pytest.raises(ValueError, match="rounds"):
        run_comparison(Comparison("toy", "", {}, [], reference="x"), rounds=0)


def test_solve_metrics_by_hand():
    curve = [
        {"env_step": 1000.0, "eval_return": 100.0, "train_s": 1.0},
        {"env_step": 2000.0, "eval_return": 480.0, "train_s": 2.5},
        {"env_step": 3000.0, "eval_return": 500.0, "train_s": 4.0},
        {"env_step": 4000.0, "eval_return": 90.0, "train_s": 5.0},
        {"env_step": 5000.0, "eval_return": 475.0, "train_s": 6.0},
    ]
    metrics = solve_metrics(curve, 475.0)
    assert metrics["steps_to_solve"] == 2000.0
    assert metrics["seconds_to_solve"] == 2.5
    assert metrics["stability"] == pytest.approx(2 / 3)  # 500 and 475 stay, 90 falls back
    assert metrics["final_return"] == 475.0
    never = solve_metrics(curve[:1], 475.0)
    assert never["steps_to_solve"] == math.inf
    assert math.isnan(never["stability"])


def test_eval_recorder_evaluates_once_per_crossed_multiple():
    recorder = EvalRecorder(lambda obs: [0] * len(obs), every=100, episodes=1)
    for step in (10, 99, 100, 150, 250, 251, 260):
        recorder.maybe_evaluate(step)
    recorder.finish(260)
    recorder.finish(260)
    assert [p["env_step"] for p in recorder.curve] == [100.0, 250.0, 260.0]
    # always pushing left ends a CartPole-v1 episode in a few steps
    assert all(0 < p["eval_return"] < 50 for p in recorder.curve)


def test_unknown_only_name_is_rejected():
    from benchmarks.budgets import SUITES

    with pytest.raises(ValueError, match="unknown nope"):
        select(SUITES["smoke"], ["nope"])
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--suite", "smoke", "--only", "nope"])
    assert exit_info.value.code == 2


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    import torch

    out = tmp_path_factory.mktemp("bench")
    threads = torch.get_num_threads()
    assert main(["run", "--suite", "smoke", "--threads", "1", "--out", str(out)]) == 0
    assert torch.get_num_threads() == threads  # the run's thread setting does not leak
    with (out / "smoke_summary.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    return out, rows


def test_smoke_suite_writes_every_result_file(smoke_run):
    out, rows = smoke_run
    for name in ("smoke_raw.csv", "smoke_summary.csv", "smoke.md", "smoke_machine.json"):
        assert (out / name).is_file()
    machine = json.loads((out / "smoke_machine.json").read_text())
    assert machine["packages"]["torch"].startswith("2.")
    assert machine["torch_threads"] == 1
    assert "OPENBLAS_NUM_THREADS" in machine["thread_environment"]
    comparisons = {row["comparison"] for row in rows}
    assert {"replay_add", "update_throughput", "cartpole_solve"} <= comparisons
    markdown = (out / "smoke.md").read_text()
    assert "## replay_add" in markdown and "## cartpole_solve" in markdown
    assert not (out / "smoke.partial").exists()  # the per-round files go once the run ends


def test_floor_always_runs_and_its_rate_is_positive(smoke_run):
    _, rows = smoke_run
    floor = [r for r in rows if r["contender"] == "torch-floor"]
    assert floor and floor[0]["status"] == "ok"
    assert float(floor[0]["median"]) > 0
    plot = smoke_run[0] / "smoke.png"
    assert plot.is_file() and plot.stat().st_size > 0


def test_a_run_read_back_gives_its_summary_and_redraws_its_figure(smoke_run, tmp_path):
    """``report.load`` (what redraws a committed figure) reads back each contender's rounds,
    status and reason as the run wrote them."""
    from benchmarks import report

    out, rows = smoke_run
    results = report.load(out, "smoke")
    by_name = {(r.comparison.name, c.name): c for r in results for c in r.contenders}
    for row in rows:
        contender = by_name[(row["comparison"], row["contender"])]
        assert (contender.status, contender.reason) == (row["status"], row["reason"])
        if row["status"] == "ok" and row["metric"]:
            median = pytest.approx(float(row["median"]), nan_ok=True)
            assert contender.median(row["metric"]) == median
    assert report.plot(results, tmp_path / "again.png") and (tmp_path / "again.png").is_file()


@pytest.mark.parametrize("contender", sorted(PEERS))
def test_missing_peers_are_skipped_with_their_reason(smoke_run, contender):
    _, rows = smoke_run
    module = PEERS[contender]
    mine = [r for r in rows if r["contender"] in (contender, f"{contender}-zoo")]
    assert mine, f"no rows for {contender}"
    if importlib.util.find_spec(module) is None:
        assert all(r["status"] == "skipped" for r in mine)
        assert all(f"{module} not importable" in r["reason"] for r in mine)
    else:  # a peer that is installed either ran or failed with a recorded reason
        assert all(r["status"] == "ok" or r["reason"] for r in mine)


@pytest.mark.skipif(
    importlib.util.find_spec("dqnlib.replay") is None, reason="dqnlib.replay not written yet"
)
def test_bulk_fill_stores_what_step_by_step_adds_store():
    import numpy as np

    from benchmarks.replay_data import make_transitions
    from benchmarks.replay_ours import fill, fill_bulk, make_buffer

    data = make_transitions(300, seed=3)
    bulk, steps = make_buffer(300), make_buffer(300)
    fill_bulk(bulk, data, chunk=128)
    fill(steps, data)
    a, b = bulk.sample(64), steps.sample(64)  # same sampler seed -> same indices
    for name in ("indices", "obs", "action", "reward", "discount", "next_obs"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    # capacity == len(data), so slot i holds transition i: discount is gamma * (1 - terminated)
    expected = np.float32(0.99) * (1 - data.terminated[a.indices])
    np.testing.assert_allclose(a.discount, expected, rtol=1e-6)


def test_device_update_runs_on_cpu_and_records_the_device(tmp_path):
    from benchmarks import device_update

    assert (
        device_update.main(
            [
                "--device",
                "cpu",
                "--updates",
                "2",
                "--rounds",
                "1",
                "--threads",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    machine = json.loads((tmp_path / "device_update-cpu_machine.json").read_text())
    assert machine["device"] == "cpu"
    with open(tmp_path / "device_update-cpu_summary.csv") as f:
        rows = list(csv.DictReader(f))
    ran = {(r["comparison"], r["contender"]) for r in rows if r["median"] not in ("", "nan")}
    for kind in ("mlp", "cnn"):  # ours and the floor always run; SB3 only where installed
        assert {
            (f"device_update_{kind}", "dqnlib"),
            (f"device_update_{kind}", "torch-floor"),
        } <= ran
    assert all(float(r["median"]) > 0 for r in rows if r["median"] not in ("", "nan"))


def test_minatar_study_keeps_finished_runs_and_reuses_only_matching_ones(tmp_path):
    from benchmarks import minatar

    result = {"variant": "dueling-ddqn", "seed": 1, "episodes": [(10, 2.0, 1.0)],
              "greedy_mean": 3.5, "seconds": 1.0, "steps_per_second": 10.0}  # fmt: skip
    minatar.save_run(tmp_path, result, 500, ("agent.lr=0.001",))
    kept = minatar.load_run(tmp_path, "dueling-ddqn", 1, 500, ("agent.lr=0.001",))
    assert kept == result
    assert minatar.load_run(tmp_path, "dueling-ddqn", 1, 600, ("agent.lr=0.001",)) is None
    assert minatar.load_run(tmp_path, "dueling-ddqn", 1, 500, ()) is None
    assert minatar.load_run(tmp_path, "dueling-ddqn-death", 1, 500, ("agent.lr=0.001",)) is None


def test_stop_at_solve_ends_a_run_at_its_first_solve():
    """With a threshold every policy reaches, the first evaluation solves: stop_at_solve ends
    the run there (one point, no stability), the default runs the whole budget."""
    from dataclasses import replace

    from benchmarks.budgets import SUITES
    from benchmarks.cartpole_solve import dqnlib_solve

    budget = replace(SUITES["smoke"], solve_threshold=1.0)
    stopped = dqnlib_solve("dueling-ddqn", budget, stop_at_solve=True)()(0)
    assert [p["env_step"] for p in stopped.series] == [budget.eval_every]
    assert stopped.metrics["steps_to_solve"] == budget.eval_every
    assert math.isnan(stopped.metrics["stability"])
    full = dqnlib_solve("dueling-ddqn", budget)()(0)
    assert full.series[-1]["env_step"] == budget.solve_steps
    assert full.metrics["stability"] == 1.0


def test_preset_trials_start_at_first_seed_with_the_overrides(monkeypatch):
    """Round r of a comparison from --first-seed F trains seed F + r (held-out seeds), with
    each --set override applied over the preset."""
    import dqnlib
    from benchmarks.budgets import SUITES
    from benchmarks.cartpole_solve import dqnlib_solve, preset_comparison

    seen, build = [], dqnlib.build_trainer

    def recording(config, *args, **kwargs):
        seen.append((config.seed, config.returns.n_step, config.network.hidden_sizes))
        return build(config, *args, **kwargs)

    monkeypatch.setattr(dqnlib, "build_trainer", recording)
    trial = dqnlib_solve(
        "dueling-ddqn", SUITES["smoke"], first_seed=3, overrides=["returns.n_step=5"]
    )()
    for round_index in (0, 2):
        trial(round_index)
    assert seen == [(3, 5, (256, 256)), (5, 5, (256, 256))]  # the preset's own n_step is 3
    names = [
        c.name for c in preset_comparison(["ddqn"], SUITES["smoke"], overrides=["a.b=1"]).contenders
    ]
    assert names == ["dqnlib:ddqn a.b=1"]


@pytest.mark.long
def test_baseline_commit_pairs_the_working_tree_with_a_commit_in_child_processes(tmp_path):
    """The old-commit comparison on tiny budgets, HEAD as the baseline: every contender runs in
    its own child process and writes its rows (the numbers mean nothing)."""
    from benchmarks import baseline_commit

    try:
        sha = baseline_commit.resolve_commit("HEAD")
    except Skip as exc:
        pytest.skip(f"no baseline commit: {exc}")
    sizes = ["--rounds", "1", "--updates", "3", "--fill", "150", "--steps", "120"]
    sizes += ["--acting-envs", "1", "3", "--acting-calls", "5"]
    sizes += ["--collect-envs", "1", "3", "--collect-steps", "60"]
    argv = ["--commit", "HEAD", *sizes, "--learning-starts", "100", "--no-plots"]
    argv += ["--out", str(tmp_path)]
    assert baseline_commit.main(argv) == 0
    tag = f"baseline_commit-{sha[:7]}"
    with (tmp_path / f"{tag}_summary.csv").open() as handle:
        rows = {(r["comparison"], r["contender"]): r for r in csv.DictReader(handle)}
    old = f"dqnlib@{sha[:7]}"
    expected = [
        ("baseline_update_throughput", "dqnlib"),
        ("baseline_update_throughput", old),
        ("baseline_update_throughput", baseline_commit.FLOOR),
        ("baseline_cartpole_env_steps", "dqnlib"),
        ("baseline_cartpole_env_steps", old),
        ("baseline_acting_x1", "dqnlib"),
        ("baseline_acting_x1", old),
        ("baseline_acting_x3", "dqnlib"),
        ("baseline_acting_x3", old),
        ("baseline_collect_x1", "dqnlib"),
        ("baseline_collect_x1", old),
        ("baseline_collect_x3", "dqnlib"),
        ("baseline_collect_x3", old),
    ]
    for key in expected:
        assert rows[key]["status"] == "ok", (key, rows[key]["reason"])
        assert float(rows[key]["median"]) > 0
    machine = json.loads((tmp_path / f"{tag}_machine.json").read_text())
    assert machine["baseline_commit"] == sha
    files = machine["worker_dqnlib"]  # each child imported its own tree's dqnlib
    assert files[old] != files["dqnlib"] and "dqnlib-baseline-" in files[old]


def test_version_worker_refuses_a_dqnlib_from_another_tree(tmp_path):
    """A worker whose root holds no dqnlib imports the installed one and says so, rather than
    measuring the wrong version."""
    from benchmarks.version_pool import Pool

    pool = Pool(threads=1, cwd=tmp_path)
    try:
        with pytest.raises(RuntimeError, match="not from"):
            pool.start("elsewhere", tmp_path)
    finally:
        pool.close()


def test_the_distributed_model_finds_the_bounding_side_by_hand():
    from benchmarks.distributed_model import Rates, bound, ceilings, simulate

    rates = Rates(actor_steps_per_s=1000, learner_updates_per_s=600, cores=2)
    # Learning at ratio 1: the learner's 600; the cores' 2 / (1/600 + 1/1000) = 750.
    assert bound(rates, 1, ratio=1.0) == (600, "learner")
    assert ceilings(rates, 3, 1, 1.0, 64)["cores"] == pytest.approx(750)
    # Collecting with 4 actors: 4000 from the actors, 2 / (1/1000) = 2000 from the cores.
    assert bound(rates, 4, ratio=0.0) == (2000, "cores")
    taking_in = Rates(1000, 600, receive_s=0.0005, cores=2)  # 2000/s at most on one core
    value, side = bound(taking_in, 4, ratio=0.0)
    assert side == "cores" and abs(value - 2 / 0.0015) < 1e-6
    net = Rates(1000, 600, transition_bytes=1000, bandwidth_bytes_per_s=5e5)
    assert bound(net, 8, ratio=0.0) == (500, "network")
    steps, updates = simulate(rates, 1, 1.0, seconds=5.0)
    assert 560 <= steps <= 600 + 100 / 5  # learner-bound, the actors a lead (100) ahead
    assert 560 <= updates <= 600
    steps, _ = simulate(Rates(1000, 600, cores=8), 4, 0.0, seconds=5.0)
    assert abs(steps - 4000) <= 50  # four actors, a core each, nothing to wait for


def test_family_report_tables_by_hand(tmp_path):
    """Two Acrobot seeds (-80 and -70: mean -75.0, std 7.1, 100k steps in 400 and 600 s:
    median 500 s, 208 env steps/s) and one unsolved CartPole seed; resumable runs skip done
    rows."""
    from benchmarks import family

    def row(env_id, seed, final, seconds, steps, solve=""):
        return {"env_id": env_id, "algorithm": "dqn", "seed": seed, "steps_to_solve": solve,
                "seconds_to_solve": "", "stability": "", "final_return": final,
                "train_seconds": seconds, "wall_seconds": seconds, "updates": 1,
                "env_steps": steps, "curve": json.dumps([[steps, final]])}  # fmt: skip

    path = tmp_path / family.RAW
    for r in (row("Acrobot-v1", 0, -80.0, 400.0, 100_000),
              row("Acrobot-v1", 1, -70.0, 600.0, 100_000),
              row("CartPole-v1", 0, 200.0, 50.0, 20_000)):  # fmt: skip
        family.append_row(path, r)
    assert family.done_runs(path) == {("Acrobot-v1", "dqn", 0), ("Acrobot-v1", "dqn", 1),
                                      ("CartPole-v1", "dqn", 0)}  # fmt: skip
    page = family.report(tmp_path).read_text()
    assert "| dqn | 2 | -75.0 (7.1) | -80.0 to -70.0 | 500 | 208 |" in page
    assert "| dqn | 1 | 0/1 | - (-) | - | - | - |" in page
    assert (tmp_path / "family_acrobot_curves.png").stat().st_size > 0
    summary = list(csv.DictReader((tmp_path / family.SUMMARY).open()))
    assert [(r["env"], r["seeds"], r["final_mean"], r["final_min"], r["final_max"],
             r["median_train_seconds"], r["median_updates"]) for r in summary] == [
        ("acrobot", "2", "-75.0", "-80.0", "-70.0", "500.0", "1.0"),
        ("cartpole", "1", "200.0", "200.0", "200.0", "50.0", "1.0"),
    ]  # fmt: skip
    assert abs(float(summary[0]["final_std"]) - 7.071) < 1e-9


def test_family_minatar_evaluation_scores_the_game():
    """Training sees the thesis' reward (-1 at the death that ends a MinAtar episode); the
    family harness' evaluation env scores the game's own reward, which is never negative."""
    pytest.importorskip("minatar")
    from benchmarks.family import evaluation_env
    from dqnlib.envs.make import make_env

    def last_reward(env):
        env.reset(seed=3)
        env.action_space.seed(3)
        while True:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                return reward

    assert last_reward(make_env("MinAtar/Breakout-v1")) == -1.0
    assert last_reward(evaluation_env("MinAtar/Breakout-v1")) == 0.0
