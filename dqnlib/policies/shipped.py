"""Policies shipped with dqnlib, with the card that says what they expect.

A shipped policy is a ``model.pt`` (``dqnlib.model_io``: tensors and JSON, loaded with
``weights_only=True``, nothing in it runs) and a card (JSON) recording what it was trained on:
the observation layout, the action set, the control period, the step sizes and workspace, the
training command and its measured success. ``load_policy`` refuses a policy whose card does
not match the environment this dqnlib builds, so a changed action set cannot pass unnoticed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dqnlib.envs.pick.commands import ACTION_NAMES
from dqnlib.envs.pick.description import describe, same_value
from dqnlib.envs.pick.description import mismatches as description_mismatches
from dqnlib.envs.pick.env import OBS_LAYOUT, PickEnv

POLICY_DIR = Path(__file__).resolve().parent / "files"


@dataclass(frozen=True)
class PolicyCard:
    """What a shipped policy was trained on and how well it does.

    Attributes:
        name: the policy's file name, without ``.pt``.
        env_id: the environment it was trained on.
        observation_layout: each vector observation field's [start, stop) slice.
        action_names: the action set, in index order.
        control_period: seconds per action.
        step_size, yaw_step, yaw_limit: what an action moves (m, rad, rad).
        workspace: ((x, y, z) low, (x, y, z) high) of the tool target (m).
        trained: how it was trained (command, seed, env steps, preset).
        success: greedy success rate per start mode, and on how many episodes.
        environment: ``description.describe`` of the env its success was measured in (its
            arm, gripper, physics, objects, task and randomisation); None on a card written
            before cards held one (only the fields above are checked then).
    """

    name: str
    env_id: str
    observation_layout: dict[str, list[int]]
    action_names: list[str]
    control_period: float
    step_size: float
    yaw_step: float
    yaw_limit: float
    workspace: list[list[float]]
    trained: dict[str, Any]
    success: dict[str, Any]
    environment: dict[str, Any] | None = None

    @classmethod
    def for_env(
        cls,
        env: PickEnv,
        *,
        name: str,
        env_id: str,
        trained: dict[str, Any],
        success: dict[str, Any],
    ) -> PolicyCard:
        """The card of a policy for ``env`` (its layout, actions, period and limits)."""
        env = env.unwrapped
        limits = env.command_limits
        return cls(
            name=name,
            env_id=env_id,
            observation_layout={k: [v.start, v.stop] for k, v in OBS_LAYOUT.items()},
            action_names=list(ACTION_NAMES),
            control_period=env.physics.timestep * env.physics.substeps,
            step_size=limits.step_size,
            yaw_step=limits.yaw_step,
            yaw_limit=limits.yaw_limit,
            workspace=[list(limits.low), list(limits.high)],
            trained=trained,
            success=success,
            environment=describe(env),
        )

    def mismatches(self, env: Any) -> list[str]:
        """How ``env`` (a ``PickEnv``, ``gym.make``'s wrappers looked through, or a robot
        bridge's declared ``description()``) differs from what the policy was trained on.

        Args:
            env: The env, or a bridge's description (a dict).

        Returns:
            One reason per mismatch (empty: it matches).

        Raises:
            ValueError: If ``env`` is no picking env.
        """
        if isinstance(env, dict) or self.environment is not None:
            actual = env if isinstance(env, dict) else describe(env)
            if self.environment is None:
                return ["the card holds no environment to compare a description with"]
            return self._contradictions() + description_mismatches(self.environment, actual)
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, PickEnv):
            raise ValueError(f"a picking policy needs a PickEnv, got {type(env).__name__}")
        other = PolicyCard.for_env(
            env, name=self.name, env_id=self.env_id, trained=self.trained, success=self.success
        )
        out = []
        for field in ("observation_layout", "action_names", "workspace"):
            if getattr(self, field) != getattr(other, field):
                out.append(field)
        for field in ("control_period", "step_size", "yaw_step", "yaw_limit"):
            if not np.isclose(getattr(self, field), getattr(other, field)):
                out.append(f"{field} ({getattr(self, field)} vs {getattr(other, field)})")
        return out

    def _contradictions(self) -> list[str]:
        """The card's own fields that disagree with its ``environment`` (an edited card)."""
        described, control = self.environment or {}, (self.environment or {}).get("control", {})
        own = {
            "observation_layout": described.get("observation", {}).get("layout"),
            "action_names": described.get("actions"),
            "workspace": control.get("workspace"),
            **{k: control.get(k) for k in ("control_period", "step_size", "yaw_step", "yaw_limit")},
        }
        return [
            f"{field} (the card's {getattr(self, field)!r}, its environment's {value!r})"
            for field, value in own.items()
            if not same_value(getattr(self, field), value)
        ]


class ShippedPolicy:
    """A greedy picking policy: vector observation in, action index out.

    Args:
        network: the Q-network (from ``dqnlib.model_io.load_model``).
        card: what it expects.
    """

    def __init__(self, network, card: PolicyCard) -> None:
        from dqnlib.evaluation import greedy_policy

        self.network = network
        self.card = card
        self._greedy = greedy_policy(network)

    def __call__(self, observation: np.ndarray) -> int:
        """The greedy action for one vector observation."""
        batch = np.asarray(observation, np.float32)[None]
        return int(self._greedy(batch)[0])


def write_policy(network, config, card: PolicyCard, env: PickEnv, directory: Path) -> Path:
    """Write ``<name>.pt`` (``save_model``) and ``<name>.json`` (the card) into ``directory``."""
    from dqnlib.model_io import save_model

    directory.mkdir(parents=True, exist_ok=True)
    save_model(
        network,
        config,
        directory / f"{card.name}.pt",
        env.observation_space,
        record={"card": card.name},
    )
    path = directory / f"{card.name}.json"
    path.write_text(json.dumps(card.__dict__, indent=2) + "\n", encoding="utf-8")
    return path


def load_policy(
    name: str = "vector", directory: Path = POLICY_DIR, env: Any = None
) -> ShippedPolicy:
    """Load a shipped policy and check its card against ``env`` (a default ``PickEnv``).

    Args:
        name: the policy's name (``vector``: the vector-observation policy shipped).
        directory: where its ``.pt`` and ``.json`` are.
        env: the environment it will act in (``gym.make``'s wrappers are looked through), or
            a robot bridge's ``description()``.

    Raises:
        FileNotFoundError: If the policy or its card is missing.
        ValueError: If the card does not match the environment: one line naming each
            mismatch (observation mode or layout, actions, control period, arm, gripper,
            physics, motion limits, task, objects or randomisation outside the trained
            ranges), or ``env`` is no picking env.
    """
    from dqnlib.model_io import load_model

    card_path = directory / f"{name}.json"
    if not card_path.is_file():
        raise FileNotFoundError(f"no policy card at {card_path}")
    card = PolicyCard(**json.loads(card_path.read_text(encoding="utf-8")))
    mismatches = card.mismatches(env if env is not None else PickEnv())
    if mismatches:
        raise ValueError(
            f"policy {name!r} was not trained for this picking env: {'; '.join(mismatches)}; "
            f"retrain it ({card.trained.get('command', 'see its card')})"
        )
    network, _ = load_model(directory / f"{name}.pt")
    return ShippedPolicy(network, card)
