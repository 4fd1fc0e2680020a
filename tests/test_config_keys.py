"""Config keys: each field declared once (its constraint checked from the declaration), and the
keys 0.3.0 moved under the part that reads them still read at their 0.2.0 place."""

import dataclasses
import json
from typing import Annotated

import pytest

from dqnlib.config import (
    AgentConfig,
    Config,
    ConfigError,
    DistributedConfig,
    TrainConfig,
    config_from_dict,
    parse_override,
)
from dqnlib.config.fields import Each, Ge, Gt, Registered, Within, check_fields, field_docs
from dqnlib.config.parse import MOVED
from dqnlib.presets import preset_file, resolve_config

OLD = {"agent.gamma": 0.9, "replay.n_step": 3, "replay.batch_size": 32}
NEW = {"returns.gamma": 0.9, "returns.n_step": 3, "train.batch_size": 32}


def _get(config: Config, dotted: str):
    section, key = dotted.split(".")
    return getattr(getattr(config, section), key)


def test_constraints_say_what_they_allow():
    assert (Ge(1).ok(1), Ge(1).ok(0), str(Ge(1))) == (True, False, ">= 1")
    assert (Gt(0).ok(0), str(Gt(0.5))) == (False, "> 0.5")
    half_open = Within(0, 1, "(]")
    assert (half_open.ok(0), half_open.ok(1), str(half_open)) == (False, True, "in (0, 1]")
    assert Each(Gt(0)).ok((1, 2)) and not Each(Gt(0)).ok((1, 0)) and Each(Gt(0)).ok("bounds")
    assert "categorical" in Registered("head", also=("q",)).choices()[1:]


def test_a_section_built_in_python_is_checked_from_its_declarations():
    with pytest.raises(ConfigError, match=r"^distributed\.actors must be an integer, got 1\.5$"):
        DistributedConfig(actors=1.5).validate()
    with pytest.raises(ConfigError, match=r"^distributed\.compress must be one of"):
        DistributedConfig(compress="zip").validate()
    with pytest.raises(ConfigError, match=r"^train\.batch_size must be > 0, got 0$"):
        TrainConfig(batch_size=0)
    with pytest.raises(ConfigError, match=r"^x\.lr_end must be >= 0 or null, got -1\.0$"):
        check_fields(AgentConfig(lr_end=-1.0), "x")


def test_a_constraint_holds_wherever_none_is_written_in_the_type():
    """``Annotated[int, Ge(1)] | None`` and ``Annotated[int | None, Ge(1)]`` check alike."""

    @dataclasses.dataclass
    class Section:
        inside: Annotated[int | None, Ge(1)] = None
        """A count, or null."""
        outside: Annotated[int, Ge(1)] | None = None
        """The same, with None written outside."""

    for name in ("inside", "outside"):
        check_fields(Section(**{name: None}), "s")
        with pytest.raises(ConfigError, match=rf"^s\.{name} must be >= 1 or null, got 0$"):
            check_fields(Section(**{name: 0}), "s")


def test_every_field_of_every_section_has_its_doc():
    config = Config()
    sections = [config, *(v for v in vars(config).values() if hasattr(v, "validate"))]
    for section in sections:
        docs = field_docs(type(section))
        assert set(docs) == set(vars(section)), type(section).__name__


@pytest.mark.parametrize(("old", "new"), list(zip(OLD, NEW, strict=True)))
def test_a_moved_key_set_at_its_old_place_lands_at_its_new_one(old, new):
    config = resolve_config("CartPole-v1", "dueling-ddqn", overrides=[f"{old}={OLD[old]}"])
    assert _get(config, new) == OLD[old]
    assert parse_override(f"{old}=1") == parse_override(f"{new}=1")


def test_moved_keys_are_read_from_a_config_json_and_a_preset_file(tmp_path):
    old = json.loads(Config().to_json())
    for dotted, value in OLD.items():
        section, key = dotted.split(".")
        old[section][key] = value
    for dotted in NEW:
        section, key = dotted.split(".")
        old[section].pop(key)
    config = config_from_dict(old)
    assert all(_get(config, dotted) == value for dotted, value in NEW.items())
    assert "gamma" not in config.to_dict()["agent"]
    path = tmp_path / "preset.json"
    path.write_text(json.dumps({"agent": {"gamma": 0.9}, "replay": {"n_step": 3}}))
    assert preset_file(path) == {"returns": {"gamma": 0.9, "n_step": 3}}
    config = resolve_config("CartPole-v1", str(path), overrides=["returns.gamma=0.5"])
    assert (config.returns.gamma, config.returns.n_step) == (0.5, 3)  # the later layer wins


def test_a_key_given_at_both_places_differently_is_refused_naming_both():
    with pytest.raises(ConfigError, match=r"agent\.gamma is returns\.gamma since 0\.3\.0"):
        config_from_dict({"agent": {"gamma": 0.9}, "returns": {"gamma": 0.99}})
    same = config_from_dict({"agent": {"gamma": 0.9}, "returns": {"gamma": 0.9}})
    assert same.returns.gamma == 0.9
    assert set(MOVED) == {("agent", "gamma"), ("replay", "n_step"), ("replay", "batch_size")}


def test_the_batch_may_not_outgrow_the_replay():
    with pytest.raises(ConfigError, match=r"train\.batch_size must be <= replay\.capacity \(64\)"):
        resolve_config(
            "CartPole-v1", None, overrides=["replay.capacity=64", "train.batch_size=128"]
        )
