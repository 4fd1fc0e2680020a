"""Every observation space a user brings: layouts, encoders, replay dtypes, masks, files."""

import json

import gymnasium as gym
import numpy as np
import pytest
import space_envs  # registers the dqnlib-test/... envs
import torch
from learning_seeds import seed
from resume_helpers import assert_resumes_bitwise

from dqnlib import build_trainer
from dqnlib.config import ConfigError
from dqnlib.envs.make import EnvError, default_vector, make_env, make_vec_env
from dqnlib.evaluation import evaluate
from dqnlib.exploration import epsilon_greedy, masked_greedy, random_actions
from dqnlib.export import export_onnx, export_torchscript, load_torchscript, onnx_available
from dqnlib.model_io import load_model, save_model
from dqnlib.networks import build_q_network
from dqnlib.networks.encoders import OneHot
from dqnlib.presets import resolve_config
from dqnlib.run.serialization import dumps, loads
from dqnlib.spaces import (
    SpaceError,
    as_tensors,
    observation_layout,
    space_from_record,
    space_record,
)
from dqnlib.training.trainer import TrainConfig

MULTI = gym.make("dqnlib-test/MultiSpaces-v0").observation_space
QUICK = ["eval.every_steps=0", "train.learning_starts=200", "replay.capacity=5000",
         "network.hidden_sizes=[32]", "early_stop.threshold=null"]  # fmt: skip


def batch_of(space, n, seed=0):
    batched = gym.vector.utils.batch_space(space, n)
    batched.seed(seed)
    return observation_layout(space).encode(batched.sample())


# ----------------------------------------------------------------------------- layouts
def test_each_leaf_is_stored_in_its_own_dtype_and_floats_are_cast_once():
    layout = observation_layout(MULTI)
    assert layout.structured and layout.shape == ()
    assert {n: (layout.dtype[n].base, layout.dtype[n].shape) for n in layout.dtype.names} == {
        "arm.gripper": (np.dtype(np.int8), (2,)),
        "arm.joints": (np.dtype(np.float32), (3,)),  # float64 in the env
        "camera": (np.dtype(np.uint8), (3, 8, 8)),
        "cue": (np.dtype(np.int64), ()),
        "extra.0": (np.dtype(np.int64), (2,)),
        "extra.1": (np.dtype(np.int16), (2,)),
    }
    assert layout.cast == {"arm.joints": "float64 -> float32"}
    one = MULTI.sample()
    encoded = layout.encode_one(one)
    np.testing.assert_array_equal(encoded["camera"][0], one["camera"])
    np.testing.assert_allclose(encoded["arm.joints"][0], one["arm"]["joints"].astype(np.float32))
    assert encoded["extra.1"][0].tolist() == one["extra"][1].tolist()
    discrete = observation_layout(gym.spaces.Discrete(4, start=2))
    assert (discrete.shape, discrete.dtype) == ((), np.dtype(np.int64))
    box64 = observation_layout(gym.spaces.Box(-1, 1, (3,), np.float64))
    assert box64.dtype == np.float32 and box64.encode(np.ones((2, 3))).dtype == np.float32


@pytest.mark.parametrize(
    ("space", "named"),
    [
        (gym.spaces.Text(4), "Text"),
        (gym.spaces.Graph(gym.spaces.Box(0, 1, (2,)), None), "Graph"),
        (gym.spaces.Sequence(gym.spaces.Discrete(3)), "Sequence"),
        (gym.spaces.OneOf([gym.spaces.Discrete(2), gym.spaces.Discrete(3)]), "OneOf"),
        (gym.spaces.Tuple([gym.spaces.Discrete(2), gym.spaces.Text(3)]), "Text"),
    ],
)
def test_spaces_that_cannot_be_encoded_are_refused_by_name(space, named):
    with pytest.raises(SpaceError, match=rf"observation space {named} .*cannot be encoded"):
        observation_layout(space)
    with pytest.raises(EnvError, match=named):
        from dqnlib.envs.make import check_spaces

        check_spaces(space, gym.spaces.Discrete(2))


def test_space_records_rebuild_the_same_layout():
    for space in (MULTI, gym.spaces.Discrete(5, start=-2), gym.spaces.MultiBinary([2, 3]),
                  gym.spaces.Box(0, 255, (4, 6, 6), np.uint8)):  # fmt: skip
        rebuilt = space_from_record(space_record(space))
        assert observation_layout(rebuilt).dtype == observation_layout(space).dtype
        assert [n for n, _ in observation_layout(rebuilt).entries] == [
            n for n, _ in observation_layout(space).entries
        ]


def test_structured_arrays_round_trip_through_safe_files():
    batch = batch_of(MULTI, 5)
    back = loads(dumps({"obs": batch}))["obs"]
    assert back.dtype == batch.dtype and back.tobytes() == batch.tobytes()


def test_nonfinite_floats_are_found_in_any_entry():
    layout = observation_layout(MULTI)
    batch = batch_of(MULTI, 3)
    batch["arm.joints"][1, 2] = np.nan
    assert layout.nonfinite(batch).tolist() == [False, True, False]


# ----------------------------------------------------------------------------- encoders
def test_one_hot_codes_by_hand():
    codes = OneHot([3, 2], start=[1, 0])
    got = codes(torch.tensor([[1, 0], [3, 1], [4, 2]]))
    expected = [[1, 0, 0, 1, 0], [0, 0, 1, 0, 1], [0, 0, 0, 0, 0]]  # out of range: zeros
    assert got.tolist() == expected
    assert OneHot([4], [-2])(torch.tensor([-2, 1])).tolist() == [[1, 0, 0, 0], [0, 0, 0, 1]]


@pytest.mark.parametrize(
    "space",
    [
        gym.spaces.Discrete(7, start=3),
        gym.spaces.MultiDiscrete([[2, 3], [4, 2]]),
        gym.spaces.MultiBinary(5),
        gym.spaces.Box(-5, 5, (4,), np.int32),
        gym.spaces.Box(-1, 1, (2, 3), np.float64),
        MULTI,
        gym.spaces.Tuple([gym.spaces.Discrete(3), gym.spaces.Box(0, 1, (2,))]),
    ],
    ids=["discrete", "multidiscrete", "multibinary", "int-box", "float64-box", "dict", "tuple"],
)
def test_a_network_builds_for_every_space_and_sees_every_entry(space, tmp_path):
    composite = isinstance(space, (gym.spaces.Dict, gym.spaces.Tuple))
    net = build_q_network(space, 3, hidden_sizes=(16,), torso="auto" if composite else "mlp")
    batch = batch_of(space, 6)
    q = net(as_tensors(batch))
    assert q.shape == (6, 3) and q.dtype == torch.float32
    other = batch_of(space, 6, seed=1)
    assert not torch.equal(q, net(as_tensors(other)))  # the inputs reach the output
    traced, meta = load_torchscript(export_torchscript(net, batch, tmp_path / "q.pt"))
    inputs = as_tensors(other)
    args = tuple(inputs.values()) if isinstance(inputs, dict) else (inputs,)
    torch.testing.assert_close(traced(*args), net(inputs))
    assert meta["n_actions"] == 3


def test_every_image_entry_gets_a_cnn_and_input_scale_is_refused_for_dicts():
    net = build_q_network(MULTI, 3)
    assert net.torso.image_names == ["camera"]
    assert set(net.torso.vector_names) == {"arm.gripper", "arm.joints", "cue", "extra.0",
                                           "extra.1"}  # fmt: skip
    with pytest.raises(ValueError, match="input_scale applies to a single vector"):
        build_q_network(MULTI, 3, input_scale=2.0)
    with pytest.raises(ValueError, match="torso must be 'auto'"):
        build_q_network(MULTI, 3, torso="nature")


# ------------------------------------------------------------------------------- masks
def test_random_actions_are_uniform_over_the_allowed_ones():
    mask = np.array([[True, False, True, False], [False, False, False, False]] * 2000)
    picks = random_actions(np.random.default_rng(0).random(len(mask)), 4, mask)
    first = picks[0::2]
    assert set(first) == {0, 2} and abs((first == 0).mean() - 0.5) < 0.03
    assert set(picks[1::2]) == {0, 1, 2, 3}  # a row with none allowed draws among all
    q = torch.tensor([[5.0, 9.0, 1.0, 3.0]])
    assert masked_greedy(q, np.array([[True, False, True, True]])).tolist() == [0]
    always = epsilon_greedy(q.repeat(500, 1), 1.0, np.random.default_rng(1),
                            mask=np.tile([False, True, False, True], (500, 1)))  # fmt: skip
    assert set(always) == {1, 3}


def test_the_targets_bootstrap_only_from_allowed_next_actions():
    env = make_vec_env("dqnlib-test/MaskedTrap-v0", 1)
    config = resolve_config("dqnlib-test/MaskedTrap-v0", None, steps=300, overrides=QUICK)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    batch = trainer.replay.sample(64)
    tensors = trainer.agent.tensors(batch)
    assert tensors.next_action_mask.dtype == torch.bool
    torch.testing.assert_close(tensors.next_action_mask, torch.as_tensor(
        batch.next_obs["action_mask"]).bool())  # fmt: skip
    assert not tensors.next_action_mask[:, 2].any()  # action 2 is never allowed
    env.close()


@pytest.mark.learning
def test_masked_env_learns_its_masked_optimum_and_unmasked_it_would_crash():
    """MaskedTrap raises on a disallowed action: training with epsilon-greedy exploration
    proves every action taken was allowed; the greedy return is the masked optimum 5.5, and
    on the even steps Q(1) - Q(0) is its true 0.9 (both lead to the same next state) within
    0.15: 0.87 to 0.92 on seeds 0-5, where an untrained network (seed 0's plays 5.5 too) has
    0.4 to 0.5."""
    config = resolve_config("dqnlib-test/MaskedTrap-v0", None, seed=seed(0), steps=3000,
                            overrides=QUICK)  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    env = make_env("dqnlib-test/MaskedTrap-v0")
    assert evaluate(trainer.agent.predict, env, 3, seed=5) == pytest.approx([5.5] * 3)
    layout = observation_layout(trainer.env.single_observation_space)
    steps = np.array([[t / 10, 0] for t in range(0, 10, 2)])  # the even steps
    even = layout.encode({"action_mask": np.array([[1, 1, 0]] * 5, np.int8), "observation": steps})
    with torch.no_grad():
        q = trainer.agent.q_network.eval()(as_tensors(even))
    assert ((q[:, 1] - q[:, 0] - 0.9).abs() < 0.15).all(), q
    unmasked = resolve_config(
        "dqnlib-test/MaskedTrap-v0",
        None,
        seed=0,
        steps=3000,
        overrides=[*QUICK, 'env_kwargs={"report_mask": false}'],
    )
    with pytest.raises(ValueError, match="action 2 is not allowed"):
        build_trainer(unmasked, progress=False).run()


@pytest.mark.parametrize("preset", ["c51", "qr-dqn", "m-dqn", "pqn"])
def test_the_family_acts_and_bootstraps_within_the_mask(preset):
    """MaskedTrap raises on a disallowed action: each family member's exploration (and
    PQN's rollouts) stays within the mask, and its targets see the next state's mask."""
    # 32 quantiles, not the generic preset's 200 (a loss of 200 x 200 pairs a sample: a minute
    # of the suite for what any count shows)
    cheaper = ["network.head_args.quantiles=32"] if preset == "qr-dqn" else []
    config = resolve_config("dqnlib-test/MaskedTrap-v0", preset, seed=1, steps=800,
                            overrides=[*QUICK, "train.num_envs=2", *cheaper])  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    assert trainer.agent.num_updates > 0
    layout = observation_layout(trainer.env.single_observation_space)
    masks = np.array([[1, 0, 0], [1, 1, 0]], np.int8)  # odd steps: only 0; even: 0 or 1
    obs = layout.encode({"action_mask": masks, "observation": np.array([[0.1, 1], [0.2, 0]])})
    greedy_actions = trainer.agent.predict(obs)
    assert greedy_actions[0] == 0 and greedy_actions[1] in (0, 1)


# ------------------------------------------------------------------- training and files
def test_a_dict_env_trains_stores_entry_dtypes_saves_loads_and_exports(tmp_path):
    config = resolve_config("dqnlib-test/MultiSpaces-v0", None, steps=600,
                            overrides=[*QUICK, "train.num_envs=2", "returns.n_step=3"])  # fmt: skip
    trainer = build_trainer(config, tmp_path / "run", progress=False)
    trainer.run()
    layout = observation_layout(trainer.env.single_observation_space)
    batch = trainer.replay.sample(32)
    assert batch.obs.dtype == layout.dtype and batch.next_obs.dtype == layout.dtype
    assert batch.obs["camera"].dtype == np.uint8 and batch.obs["camera"].shape == (32, 3, 8, 8)
    space = trainer.env.single_observation_space
    save_model(trainer.agent.q_network, config, tmp_path / "model.pt", space)
    network, _ = load_model(tmp_path / "model.pt")
    obs = batch_of(space, 8)
    trainer.agent.q_network.eval()
    with torch.no_grad():
        expected = trainer.agent.q_network(as_tensors(obs))
        torch.testing.assert_close(network(as_tensors(obs)), expected)
    if onnx_available():
        from dqnlib.export import run_onnx

        path = export_onnx(network, obs, tmp_path / "q.onnx")
        np.testing.assert_allclose(run_onnx(path, obs), network(as_tensors(obs)).detach().numpy(),
                                   atol=1e-5)  # fmt: skip
    predicted = trainer.agent.predict({k: obs[k] for k in obs.dtype.names})
    assert predicted.tolist() == trainer.agent.predict(obs).tolist()


def test_model_file_records_the_space_and_the_cast(tmp_path):
    import json

    space = gym.spaces.Box(-1, 1, (3,), np.float64)
    net = build_q_network(space, 2, hidden_sizes=(8,))
    config = resolve_config(
        "CartPole-v1", None, overrides=["network.hidden_sizes=[8]", "network.dueling=false"]
    )
    path = save_model(net, config, tmp_path / "model.pt", space)
    meta = json.loads(torch.load(path, weights_only=True)["meta"])
    assert meta["observation_cast"] == {"": "float64 -> float32"}
    assert meta["observation_space"] == {"type": "Box", "shape": [3], "dtype": "float64"}
    loaded, _ = load_model(path)
    x = torch.randn(4, 3)
    torch.testing.assert_close(loaded(x), net.eval()(x))
    torch.testing.assert_close(loaded(x.double()), net(x))  # float64 input is cast too


# async: its worker processes' RNG states too, in the slow tier (a minute; the async run
# equal to the sync one is test_async_workers_give_the_sync_run_exactly)
@pytest.mark.long  # half a minute (sync) and a minute (async): the slow tier
@pytest.mark.parametrize("vector", ["sync", "async"])
def test_a_dict_run_resumes_bitwise(tmp_path, vector):
    config = resolve_config("dqnlib-test/MultiSpaces-v0", None, seed=3, steps=1200,
                            overrides=[*QUICK, "checkpoint.every_steps=400", "checkpoint.keep=5",
                                       "eval.every_steps=400", "eval.episodes=2",
                                       f'train.vector="{vector}"'])  # fmt: skip
    config.imports = ["space_envs"]
    assert assert_resumes_bitwise(config, tmp_path) == 400


# ------------------------------------------------------------------------------ learning
@pytest.mark.long
@pytest.mark.learning
def test_a_discrete_observation_env_reaches_its_optimum():
    """DiscreteChain: 5 moves right pay 4 x -0.01 + 1 = 0.96, the best return there is. The
    reward travels 5 states back: the target network syncs every 100 steps (the default 500
    gave 6 syncs in the run, learning it on some seeds only)."""
    config = resolve_config("dqnlib-test/DiscreteChain-v0", None, seed=seed(0), steps=3000,
                            overrides=[*QUICK, "agent.target_update_period=100",
                                       "exploration.eps_steps=1500"])  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    returns = evaluate(trainer.agent.predict, make_env("dqnlib-test/DiscreteChain-v0"), 3, seed=1)
    assert returns == pytest.approx([0.96] * 3)


@pytest.mark.long
@pytest.mark.learning
@pytest.mark.parametrize("env_id", ["dqnlib-test/DictTarget-v0", "dqnlib-test/FlatDictTarget-v0"])
def test_a_dict_env_and_its_flattened_float64_box_reach_the_optimum(env_id):
    """DictTarget (Discrete(3, start=-1) actions; the env raises on any other): greedy walks
    straight to the target, 1 - 0.05 x (distance - 1), on every held-out start."""
    config = resolve_config(env_id, None, seed=seed(0), steps=8000, overrides=QUICK)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    env = make_env(env_id)
    returns = evaluate(trainer.agent.predict, env, 10, seed=7)
    probe = space_envs.DictTarget()
    optimum = []
    for i in range(10):
        probe.reset(seed=7 if i == 0 else None)
        optimum.append(1 - 0.05 * (abs(probe.target - probe.position) - 1))
    assert returns == pytest.approx(optimum)


# ---------------------------------------------------------------------------- vector envs
@pytest.mark.long
def test_async_workers_give_the_sync_run_exactly(tmp_path):
    runs = {}
    for vector in ("sync", "async"):
        config = resolve_config("dqnlib-test/DictTarget-v0", None, seed=2, steps=800,
                                overrides=[*QUICK, "train.num_envs=2",
                                           f'train.vector="{vector}"'])  # fmt: skip
        config.imports = ["space_envs"]  # what a spawned worker imports to know the env
        trainer = build_trainer(config, tmp_path / vector, progress=False)
        trainer.run()
        runs[vector] = trainer
        assert trainer.collector.state_dict()["env_rngs"] is not None
    import pandas as pd

    sync, asynchronous = (pd.read_csv(tmp_path / v / "episodes.csv") for v in ("sync", "async"))
    columns = ["episode", "step", "episode_return", "length"]
    pd.testing.assert_frame_equal(sync[columns], asynchronous[columns])
    for name, value in runs["sync"].agent.q_network.state_dict().items():
        assert torch.equal(value, runs["async"].agent.q_network.state_dict()[name]), name
    runs["async"].env.close()


def test_auto_picks_the_backend_the_vector_benchmark_found_faster(tmp_path):
    assert default_vector("CartPole-v1", 32) == "sync"  # async 4-9x slower
    assert default_vector("dqnlib/Pick-v1", 8) == "sync"  # as fast or faster on 2 cores
    assert default_vector("ALE/Pong-v5", 8) == "async"  # 1.13x
    assert default_vector("ALE/Pong-v5", 4) == "sync"
    assert TrainConfig().vector == "auto"
    config = resolve_config("CartPole-v1", None, seed=0, steps=10, overrides=["train.num_envs=2"])
    trainer = build_trainer(config, tmp_path / "run", progress=False)
    assert isinstance(trainer.env, gym.vector.SyncVectorEnv)
    recorded = json.loads((tmp_path / "run" / "config.json").read_text())
    assert recorded["train"]["vector"] == "sync"  # the record names what ran, not "auto"
    trainer.env.close()


@pytest.mark.parametrize("observation", ["image", "image+proprio"])
def test_the_camera_arm_renders_in_spawned_workers(observation):
    """A forked worker cannot use its parent's rendering context; spawned ones render."""
    pytest.importorskip("dqnlib.envs.pick")  # sets MUJOCO_GL=egl (headless) before MuJoCo loads
    from dqnlib.envs import PICK_ID
    from dqnlib.envs.pick import PROPRIO_SIZE

    try:
        env = make_vec_env(PICK_ID, 2, vector="async", observation=observation)
    except RuntimeError as err:  # the parent's own probe cannot render: no GL here at all
        pytest.skip(f"no working GL backend for offscreen rendering: {err}")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.zeros(2, int))
    image = obs if observation == "image" else obs["image"]
    assert image.shape == (2, 84, 84, 3) and image.dtype == np.uint8 and image.std() > 0
    if observation == "image+proprio":
        assert obs["proprio"].shape == (2, PROPRIO_SIZE) and np.isfinite(obs["proprio"]).all()
    env.close()


def test_a_bad_vector_backend_is_refused():
    with pytest.raises(EnvError, match="vector must be 'auto' or one of"):
        make_vec_env("CartPole-v1", 2, vector="threads")
    with pytest.raises(ConfigError, match=r"train\.vector"):
        resolve_config("CartPole-v1", None, overrides=['train.vector="threads"'])


# ------------------------------------------------------------------- frames in an entry
def test_a_frame_stack_entry_keeps_each_frame_once_and_comes_back_exactly():
    """Two replays fed the same 3-step transitions of StackedDict: the one with the frame
    stack entry in a FrameStorage returns the same bytes as plain arrays, in a third of the
    memory (each 64-byte frame once instead of about 2 x 4 times)."""
    from dqnlib.replay import (
        ArrayStorage,
        EntryFrameStorage,
        NStepInlet,
        ReplayBuffer,
        UniformSampler,
    )

    env = make_vec_env("dqnlib-test/StackedDict-v0", 2)
    layout = observation_layout(env.single_observation_space)
    capacity = 400

    def replay(storage):
        buffer = ReplayBuffer(
            capacity, (), layout.dtype, sampler=UniformSampler(seed=0), storage=storage
        )
        return buffer, NStepInlet(buffer, num_envs=2, n_step=3, gamma=0.9)

    frames, frames_in = replay(EntryFrameStorage(capacity, layout.dtype, "frames"))
    arrays, arrays_in = replay(ArrayStorage(capacity, (), layout.dtype))
    obs = layout.encode(env.reset(seed=0)[0])
    rng = np.random.default_rng(0)
    for _ in range(600):  # wraps the 400 slots
        action = rng.integers(2, size=2)
        nxt, reward, terminated, truncated, _ = env.step(action)
        nxt = layout.encode(nxt)
        for inlet in (frames_in, arrays_in):
            inlet.add(obs, action, reward, nxt, terminated, truncated)
        done = terminated | truncated
        obs = layout.encode(env.reset(options={"reset_mask": done})[0]) if done.any() else nxt
    a, b = frames.sample(128), arrays.sample(128)
    for field in ("obs", "next_obs", "action", "reward", "discount"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    assert frames.storage.nbytes() < 0.4 * capacity * 2 * layout.dtype.itemsize  # 0.31 here
    state = loads(dumps(frames.state_dict()))
    again, _ = replay(EntryFrameStorage(capacity, layout.dtype, "frames"))
    again.load_state_dict(state)
    assert again.sample(16).obs.tobytes() == replay_sample(frames, 16).obs.tobytes()


def replay_sample(replay, n):
    """A sample from a copy of ``replay``'s sampler state, leaving ``replay`` as it was."""
    state = replay.state_dict()
    batch = replay.sample(n)
    replay.load_state_dict(state)
    return batch


def test_a_dict_run_picks_the_entry_frame_storage_by_itself():
    from dqnlib.replay import EntryFrameStorage

    config = resolve_config("dqnlib-test/StackedDict-v0", None, steps=300, overrides=QUICK)
    trainer = build_trainer(config, progress=False)
    assert isinstance(trainer.replay.storage, EntryFrameStorage)
    trainer.run()
    assert trainer.replay.sample(8).obs["frames"].shape == (8, 4, 8, 8)


# ------------------------------------------------------------------------------ envpool
def test_envpool_steps_like_a_vector_env_that_never_resets_itself():
    """EnvPool's CartPole behind the collector's contract: a finished env is reset only when
    asked (reset_mask), so every step after it continues from the reset observation; a run
    trains through it, and the seed decides the episodes."""
    pytest.importorskip("envpool")
    env = make_vec_env("CartPole-v1", 3, vector="envpool")
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.DISABLED
    obs, _ = env.reset(seed=5)
    lengths, steps, resets = np.zeros(3, int), 0, 0
    fresh = np.zeros(3, bool)
    while steps < 200:
        before = obs
        obs, _, terminated, truncated, _ = env.step(np.ones(3, int))  # always push right
        # A step right after a reset is a real step: the cart gains about 0.195 m/s (force
        # 10 N x 0.02 s / 1.1 kg, less the pole's share), not a second reset's new state.
        np.testing.assert_allclose(obs[fresh, 1] - before[fresh, 1], 0.195, atol=0.03)
        lengths += 1
        steps += 1
        done = terminated | truncated
        fresh = np.zeros(3, bool)
        if done.any():
            assert (lengths[done] < 30).all()  # pushing right ends an episode fast
            reset, _ = env.reset(options={"reset_mask": done})
            np.testing.assert_array_equal(reset[~done], obs[~done])  # the others untouched
            obs = reset
            assert np.abs(obs[done]).max() <= 0.05  # CartPole's start states
            lengths[done], fresh, resets = 0, done, resets + int(done.sum())
    assert resets > 10
    again = make_vec_env("CartPole-v1", 3, vector="envpool")
    np.testing.assert_array_equal(again.reset(seed=5)[0], make_vec_env(
        "CartPole-v1", 3, vector="envpool").reset(seed=5)[0])  # fmt: skip
    config = resolve_config(
        "CartPole-v1",
        None,
        steps=600,
        overrides=[*QUICK, 'train.vector="envpool"', "train.num_envs=2"],
    )
    trainer = build_trainer(config, progress=False)
    trainer.run()
    assert trainer.state.step >= 600 and trainer.state.episodes > 0
    with pytest.raises(EnvError, match="EnvPool has no env 'dqnlib-test/DictTarget-v0'"):
        make_vec_env("dqnlib-test/DictTarget-v0", 2, vector="envpool")


def test_the_cli_refuses_a_text_observation_in_one_line_and_writes_nothing(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    run_dir = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "dqnlib", "train", "dqnlib-test/TextObservation-v0", "--import",
         "tests.space_envs", "--steps", "100", "--run-dir", str(run_dir), "--no-progress"],
        cwd=root, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "observation space Text" in lines[0] and "Traceback" not in lines[0]
    assert not run_dir.exists()


def test_a_read_only_batch_becomes_a_tensor_of_its_own_without_a_warning():
    # Ray's object store hands batches out read-only; torch warns on such arrays and a tensor
    # sharing their memory could be written to. to_tensor copies them (and only them).
    import warnings

    from dqnlib.spaces import to_tensor

    frozen = np.arange(6, dtype=np.float32).reshape(2, 3)
    frozen.flags.writeable = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tensor = to_tensor(frozen)
    assert torch.equal(tensor, torch.arange(6, dtype=torch.float32).reshape(2, 3))
    tensor += 1
    assert frozen[0, 0] == 0  # its own memory
    live = np.zeros(3, dtype=np.float32)
    to_tensor(live)[0] = 5  # a writable array is still shared, not copied
    assert live[0] == 5
