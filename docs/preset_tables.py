"""The presets page's tables, rendered from the preset files at build time (``docs/hooks.py``).

One section per env that has a preset file (plus one for the generic presets any env gets):
the file's ``_doc`` (what the presets follow, and how they differ from it), then one row per
preset that fits the env (``dqnlib.presets.available_presets``) with the hyperparameters of
the config it resolves to. Nothing here is typed by hand, so the page cannot drift from the
files.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

from dqnlib.presets import GENERIC, available_presets, default_preset, resolve_config

COLUMNS = (
    "preset", "rule", "network", "lr", "gamma", "batch", "replay", "n-step", "target",
    "exploration", "learning", "budget",
)  # fmt: skip


def preset_files() -> dict[str, dict[str, Any]]:
    """Env id -> its preset file's contents, in file-name order (the generic file and the
    offline runs' ``offline.json``, which docs/offline.md describes, excluded)."""
    files = sorted(
        p for p in resources.files("dqnlib.presets").iterdir() if p.name.endswith(".json")
    )
    out = {}
    for path in files:
        stem = path.name.removesuffix(".json")
        if stem not in (GENERIC, "offline"):
            out[stem.replace("_", "/", 1) if "_" in stem else stem] = json.loads(path.read_text())
    return out


def _number(value: float) -> str:
    if float(value).is_integer() and abs(value) >= 1:
        return f"{int(value):,}"
    return f"{value:g}"


def _args(args: dict[str, Any]) -> str:
    """``{"a": 1, "b": {"c": 2}}`` as ``a 1, b (c 2)``."""
    return ", ".join(
        f"{k} ({_args(v)})" if isinstance(v, dict) else f"{k} {v}" for k, v in sorted(args.items())
    )


def _rule(config: Any) -> str:
    rule = config.agent.rule
    args = _args({k: v for k, v in rule.args.items() if k != "loss"})
    loss = rule.args.get("loss")
    text = rule.name + (f" ({args})" if args else "")
    return text + (f", {loss} loss" if loss else "")


def _network(config: Any) -> str:
    net = config.network
    torso = (
        "x".join(str(h) for h in net.hidden_sizes) if net.torso in ("auto", "mlp") else net.torso
    )
    if net.torso == "auto":
        torso = f"auto ({torso} MLP)"
    parts = [torso, "dueling" if net.dueling else "", net.head if net.head != "q" else ""]
    parts += ["noisy" if net.noisy else "", "LayerNorm" if net.layer_norm else ""]
    parts += [f"input scale {net.input_scale}" if net.input_scale is not None else ""]
    return ", ".join(p for p in parts if p)


def _replay(config: Any) -> str:
    replay = config.replay
    if config.learner.name != "replay":
        return f"none ({config.learner.name} learner: {_args(config.learner.args)})"
    sampler = replay.sampler.name + (
        f" ({_args(replay.sampler.args)})" if replay.sampler.args else ""
    )
    text = f"{_number(replay.capacity)} {sampler}"
    for partition in replay.partitions:
        text += f" + {partition.name} {_number(partition.capacity)} (share {partition.share})"
    return text


def _target(config: Any) -> str:
    agent = config.agent
    if config.learner.name != "replay":
        return "none"
    if agent.target_update == "hard":
        return f"copy every {_number(agent.target_update_period)} updates"
    return f"Polyak tau {agent.tau:g}"


def row(env_id: str, preset: str) -> list[str]:
    """The table row of ``preset`` for ``env_id``, from the config it resolves to."""
    config = resolve_config(env_id, preset)
    explore, train = config.exploration, config.train
    exploration = f"{explore.eps_start:g} -> {explore.eps_end:g} over {_number(explore.eps_steps)}"
    learning = (
        f"from {_number(train.learning_starts)}, {train.gradient_steps} per {train.train_every}"
    )
    if train.num_envs > 1:
        learning += f", {train.num_envs} envs"
    name = f"`{preset}`" + (" (default)" if preset == default_preset(env_id) else "")
    return [
        name, _rule(config), _network(config), f"{config.agent.lr:g}", f"{config.returns.gamma:g}",
        str(config.train.batch_size), _replay(config), str(config.returns.n_step),
        _target(config), exploration, learning, _number(train.total_steps),
    ]  # fmt: skip


def _table(env_id: str, presets: list[str]) -> str:
    """The settings every preset shares as one list, then a table of the columns that differ
    (a table of all twelve would not fit a page's width)."""
    rows = [row(env_id, p) for p in presets]
    shared = [i for i in range(1, len(COLUMNS)) if len({r[i] for r in rows}) == 1]
    varying = [i for i in range(len(COLUMNS)) if i not in shared]
    lines = []
    if shared:
        lines.append(
            "Every preset here: " + "; ".join(f"{COLUMNS[i]} {rows[0][i]}" for i in shared)
        )
        lines.append("")
    lines += ["| " + " | ".join(COLUMNS[i] for i in varying) + " |", "|" + "---|" * len(varying)]
    lines += ["| " + " | ".join(r[i] for i in varying) + " |" for r in rows]
    return "\n".join(lines)


def render() -> str:
    """Every section of the presets page."""
    parts = []
    for env_id, data in preset_files().items():
        presets = available_presets(env_id)
        parts.append(f"## {env_id}\n\n{data.get('_doc', '')}\n\n{_table(env_id, presets)}\n")
    generic = json.loads((resources.files("dqnlib.presets") / f"{GENERIC}.json").read_text())
    example = "MyEnv-v0"  # any id without a preset file: the generic presets alone
    parts.append(
        "## Any other environment\n\n"
        f"{generic['_doc']}\n\nAs they resolve for an env with no preset file of its own "
        f"(here `{example}`: the library's defaults under each):\n\n"
        f"{_table(example, available_presets(example))}\n"
    )
    return "\n".join(parts)
