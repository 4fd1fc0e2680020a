"""Config: typed coercion, validation naming the key, presets, overrides."""

import json

import gymnasium as gym
import numpy as np
import pytest

from dqnlib.config import Config, ConfigError, config_from_dict, parse_override
from dqnlib.presets import available_presets, preset_overrides, resolve_config


def test_defaults_validate_and_round_trip_through_json():
    config = Config().validate()
    again = config_from_dict(json.loads(config.to_json()))
    assert again == config


def test_override_parsing_reads_json_values_and_nests_keys():
    assert parse_override("agent.lr=5e-4") == {"agent": {"lr": 5e-4}}
    assert parse_override("network.dueling=true") == {"network": {"dueling": True}}
    assert parse_override("env_id=Acrobot-v1") == {"env_id": "Acrobot-v1"}
    assert parse_override("network.hidden_sizes=[64,64]") == {"network": {"hidden_sizes": [64, 64]}}
    with pytest.raises(ConfigError, match="key=value"):
        parse_override("agent.lr")


def test_resolution_order_defaults_preset_flags_sets():
    config = resolve_config(
        "CartPole-v1", "dueling-ddqn", seed=3, steps=1234, overrides=["agent.lr=0.0005"]
    )
    assert config.network.dueling is True
    assert config.agent.rule.name == "td" and config.agent.rule.args["target"] == "double"
    assert config.seed == 3 and config.train.total_steps == 1234
    assert config.agent.lr == 0.0005
    assert config.network.hidden_sizes == (256, 256)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("agent.lr=-1", "agent.lr must be > 0"),
        ("returns.gamma=1.5", r"returns.gamma must be in \[0, 1\]"),
        ("replay.capacity=0", "replay.capacity must be > 0"),
        ("train.batch_size=0", "train.batch_size must be > 0"),
        ("agent.lr=fast", "agent.lr must be a number"),
        ("agent.lr_end=-0.1", r"agent.lr_end must be >= 0 or null"),
        ("agent.lr_steps=0", r"agent.lr_steps must be >= 1 or null"),
        ("agent.lr_steps=2.5", "agent.lr_steps must be an integer"),
        ("train.total_steps=1.5", "train.total_steps must be an integer"),
        ("network.dueling=1", "network.dueling must be true or false"),
        ("agent.lrr=0.1", "unknown config key agent.lrr"),
        ("nonsense=1", "unknown config key nonsense"),
    ],
)
def test_bad_values_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config("CartPole-v1", None, overrides=[override])


def test_unknown_part_names_are_refused_naming_the_key():
    # Names are registered parts: they resolve when the parts are built (a user's module,
    # passed with --import, may register them), with the key and the registered names.
    from dqnlib.builders import build_agent, build_replay

    obs = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    for override in ("agent.target=triple", "agent.rule.args.target=triple"):  # 0.1.0, 0.2 keys
        config = resolve_config("CartPole-v1", None, overrides=[override])
        with pytest.raises(ConfigError, match=r"agent\.rule.*unknown target 'triple'.*double"):
            build_agent(config, obs, gym.spaces.Discrete(2))
    config = config_from_dict({"replay": {"partitions": [{"name": "x", "route": "sometimes"}]}})
    with pytest.raises(ConfigError, match=r"replay.partitions\[0\].route.*'sometimes'"):
        build_replay(config, obs)


def test_partition_config_is_validated():
    with pytest.raises(ConfigError, match=r"replay.partitions\[0\].key"):
        config_from_dict({"replay": {"partitions": [{"name": "x", "route": "key"}]}})
    with pytest.raises(ConfigError, match="uniquely named"):
        config_from_dict({"replay": {"partitions": [{"name": "a"}, {"name": "a"}]}})
    share = config_from_dict({"replay": {"partitions": [{"share": 8}]}}).replay.partitions[0].share
    assert share == 8 and isinstance(share, int)


def test_cartpole_presets_exist_with_failure_variants():
    names = available_presets("CartPole-v1")
    for name in (
        "dqn",
        "ddqn",
        "dueling-ddqn",
        "dqn-failure",
        "ddqn-failure",
        "dueling-ddqn-failure",
        "dueling-ddqn-small",
        "dueling-ddqn-fast",
        "dueling-ddqn-scaled",
    ):
        assert name in names
    assert resolve_config("CartPole-v1", "dueling-ddqn-small").network.hidden_sizes == (128, 128)
    fast = resolve_config("CartPole-v1", "dueling-ddqn-fast")
    assert fast.network.hidden_sizes == (128, 128) and fast.network.dueling
    assert (fast.train.train_every, fast.train.gradient_steps) == (8, 8)  # one update per step
    failure = resolve_config("CartPole-v1", "ddqn-failure")
    assert [p.route.name for p in failure.replay.partitions] == ["terminated"]
    assert resolve_config("CartPole-v1", "dqn").agent.rule.args["target"] == "dqn"


def test_input_scale_takes_factors_or_bounds():
    scale = config_from_dict({"network": {"input_scale": [2, 2, 10, 2]}}).network.input_scale
    assert scale == (2.0, 2.0, 10.0, 2.0)
    assert config_from_dict({"network": {"input_scale": "bounds"}}).network.input_scale == "bounds"
    assert config_from_dict({}).network.input_scale is None
    for bad in ([0, 1], [], [float("inf")], [-2.0]):
        with pytest.raises(ConfigError, match=r"network\.input_scale"):
            config_from_dict({"network": {"input_scale": bad}})
    with pytest.raises(ConfigError, match=r"must be a list, got 'bound'; or .*one of \['bounds'\]"):
        config_from_dict({"network": {"input_scale": "bound"}})
    scaled = resolve_config("CartPole-v1", "dueling-ddqn-scaled")
    assert scaled.network.input_scale == "bounds" and scaled.network.hidden_sizes == (128, 128)
    assert (scaled.train.train_every, scaled.train.gradient_steps) == (8, 8)


def test_unknown_preset_lists_the_available_ones():
    with pytest.raises(ConfigError, match=r"unknown preset 'fast'.*ddqn"):
        preset_overrides("CartPole-v1", "fast")


def test_generic_presets_serve_any_env():
    config = resolve_config("Acrobot-v1", "dueling-ddqn")
    assert config.env_id == "Acrobot-v1" and config.network.dueling


def test_env_kwargs_reach_the_training_and_evaluation_envs():
    from dqnlib import build_trainer

    config = resolve_config(
        "CartPole-v1", "dqn", seed=0, steps=300,
        overrides=["env_kwargs.max_episode_steps=20", "eval.every_steps=100", "eval.episodes=2",
                   "early_stop.threshold=null", "train.learning_starts=1000"],
    )  # fmt: skip
    assert config.env_kwargs == {"max_episode_steps": 20}
    trainer = build_trainer(config, progress=False)
    trainer.run()
    assert trainer.env.envs[0].spec.max_episode_steps == 20
    evals = [c for c in trainer.callbacks if type(c).__name__ == "EvalCallback"]
    assert evals and evals[0].history
    assert all(max(r.returns) <= 20 for r in evals[0].history)  # CartPole: return = length


def test_env_kwargs_the_env_does_not_take_are_named():
    from dqnlib.builders import EnvError, make_env

    with pytest.raises(EnvError, match=r"env_kwargs.*no_such_option"):
        make_env("CartPole-v1", no_such_option=1)
    with pytest.raises(ConfigError, match="env_kwargs must be a mapping"):
        config_from_dict({"env_kwargs": [1, 2]})


ENV_IDS = ["CartPole-v1", "Acrobot-v1", "MinAtar/Breakout-v1", "MinAtar/SpaceInvaders-v1",
           "ALE/BeamRider-v5", "dqnlib/Pick-v1", "Pendulum-v1", "MountainCar-v0"]  # fmt: skip


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_preset_of_every_preset_file_is_a_valid_config(env_id):
    """A generic preset merged under an env's base must still validate (e.g. PQN with an
    env whose base uses n-step returns needs its own entry)."""
    names = available_presets(env_id)
    assert {"c51", "qr-dqn", "iqn", "m-dqn", "m-iqn", "rainbow", "pqn"} <= set(names)
    for name in names:
        resolve_config(env_id, name)


def test_the_death_partition_is_listed_only_for_envs_that_report_a_lost_life():
    # dueling-ddqn-death routes on info["life_lost"], which the pixel pipelines add: listed for
    # MinAtar and Atari ids (with or without a preset file of their own), not for CartPole or
    # LunarLander, whose partition would stay empty; still usable by name for an env that
    # reports the flag.
    for env_id in ("MinAtar/Breakout-v1", "MinAtar/Asterix-v1", "ALE/BeamRider-v5"):
        assert "dueling-ddqn-death" in available_presets(env_id), env_id
    for env_id in ("CartPole-v1", "LunarLander-v3", "dqnlib/Pick-v1"):
        assert "dueling-ddqn-death" not in available_presets(env_id), env_id
        assert "dueling-ddqn" in available_presets(env_id)
    (death,) = resolve_config("CartPole-v1", "dueling-ddqn-death").replay.partitions
    assert death.name == "death" and "life_lost" in str(death.route)


@pytest.mark.parametrize("env_id", [*ENV_IDS, "LunarLander-v3"])
def test_an_env_base_does_not_undo_what_makes_rainbow_rainbow(env_id):
    # The env files' bases set epsilon-greedy schedules and 1-step returns for their DQNs;
    # merged over the generic Rainbow they used to turn it into an epsilon-greedy 1-step
    # agent on Atari, MinAtar and the arm. generic.json's _defining keeps them.
    config = resolve_config(env_id, "rainbow")
    assert config.returns.n_step == 3
    assert config.exploration.eps_start == config.exploration.eps_end == 0.0
    assert config.network.noisy and config.replay.sampler.name == "prioritized"


def test_the_shipped_lunarlander_preset_is_the_studys_best_trial():
    # dqnlib/presets/LunarLander-v3.json's 'tuned' is what `dqnlib tune` exported (trial 34 of
    # benchmarks/studies/lunarlander-3seeds), evaluated on 10 episodes as in the comparison.
    from pathlib import Path

    best = Path(__file__).parents[1] / "benchmarks/studies/lunarlander-3seeds/best_preset.json"
    shipped = resolve_config("LunarLander-v3", "tuned", seed=10).to_dict()
    exported = resolve_config("LunarLander-v3", str(best), seed=10).to_dict()
    assert exported["eval"]["episodes"] == 5 and shipped["eval"]["episodes"] == 10
    for record in (shipped, exported):
        record.pop("eval")
    assert shipped == exported
    assert "tuned" in available_presets("LunarLander-v3")
    assert resolve_config("LunarLander-v3", None).agent.lr != shipped["agent"]["lr"]  # not default
