"""The library's own parts, registered by name (what a config's names resolve to)."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym

from dqnlib.exploration import EpsilonGreedy, RandomEpisodes
from dqnlib.math.losses import LossFn, huber_loss, mse_loss
from dqnlib.math.recurrent import RescaledTarget
from dqnlib.math.targets import DoubleDQNTarget, DQNTarget
from dqnlib.networks import build_q_network
from dqnlib.networks.distributional import CategoricalHead, ImplicitQuantileHead, QuantileHead
from dqnlib.networks.offline_heads import BCQHead, MultiHead
from dqnlib.registry import build, register
from dqnlib.replay import (
    PrioritizedSampler,
    UniformSampler,
    route_flag,
    route_none,
    route_terminated,
)
from dqnlib.rules import (
    CategoricalRule,
    ImplicitQuantileRule,
    LambdaReturnRule,
    MunchausenRule,
    QuantileRule,
)
from dqnlib.rules.conservative import CQLRule, QuantileCQLRule
from dqnlib.rules.offline import BCQRule, BehaviourCloningRule, REMRule
from dqnlib.rules.td import TDRule
from dqnlib.schedules import Linear
from dqnlib.training.rollout import RolloutSchedule
from dqnlib.training.updates import ReplaySchedule


def _loss(fn: LossFn, **args: Any) -> LossFn:
    return functools.partial(fn, **args) if args else fn


def td_rule(
    target: str = "double",
    loss: str = "huber",
    fuse_online: bool = False,
    value_rescaling: bool = False,
) -> TDRule:
    """The TD rule with a registered target rule and loss (each a name); ``fuse_online``: one
    online forward over obs and next_obs together (``TDRule``); ``value_rescaling``: the
    target in R2D2's rescaled values (``RescaledTarget``).

    Args:
        target: A registered target name ("double": Double DQN, "dqn": DQN's max).
        loss: A registered loss name ("huber" or "mse").
        fuse_online: Whether to fuse the two online forwards of a Double DQN target.
        value_rescaling: Whether the networks learn h(Q), y = h(r + discount h^-1(Q')).

    Raises:
        RegistryError: If a name is not registered.
    """
    rule = build("target", target, {})
    if value_rescaling:
        rule = RescaledTarget(rule)
    return TDRule(rule, build("loss", loss, {}), fuse_online)


def munchausen_rule(
    alpha: float = 0.9, temperature: float = 0.03, l0: float = -1.0, loss: str = "huber"
) -> MunchausenRule:
    """M-DQN with its constants and a registered TD loss.

    Args:
        alpha: The bonus scale (the paper's 0.9).
        temperature: The entropy temperature (0.03).
        l0: The log-policy clip (-1).
        loss: A registered loss name.

    Raises:
        RegistryError: If ``loss`` is not registered.
        ValueError: If a constant is out of range.
    """
    return MunchausenRule(
        {"alpha": alpha, "temperature": temperature, "l0": l0}, build("loss", loss, {})
    )


def lambda_return_rule(loss: str = "mse") -> LambdaReturnRule:
    """PQN's regression onto Q(lambda) returns with a registered loss.

    Args:
        loss: A registered loss name; default "mse", as PQN.

    Raises:
        RegistryError: If ``loss`` is not registered.
    """
    return LambdaReturnRule(build("loss", loss, {}))


def prioritized(
    seed: int,
    alpha: float = 0.6,
    beta_start: float = 0.4,
    beta_end: float = 1.0,
    beta_steps: int = 100_000,
    eps: float = 1e-6,
) -> PrioritizedSampler:
    """Proportional PER with beta annealed linearly from ``beta_start`` to ``beta_end``.

    Args:
        seed: The sampler's seed (given by dqnlib).
        alpha: The priority exponent.
        beta_start: beta at step 0, in [0, 1].
        beta_end: beta from ``beta_steps`` on, in [0, 1].
        beta_steps: Env steps of the linear anneal (>= 1).
        eps: Added to every priority.

    Raises:
        ValueError: If a value is out of range.
    """
    for name, value in (("beta_start", beta_start), ("beta_end", beta_end)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    if beta_steps < 1:
        raise ValueError(f"beta_steps must be >= 1, got {beta_steps!r}")
    return PrioritizedSampler(alpha, Linear(beta_start, beta_end, beta_steps), eps, seed=seed)


def epsilon_greedy(
    seed: int,
    n_actions: int,
    eps_start: float = 1.0,
    eps_end: float = 0.05,
    eps_steps: int = 10_000,
    random_episode_every: int | None = None,
) -> EpsilonGreedy:
    """epsilon-greedy with a linear decay and optional fully random episodes.

    Args:
        seed: The exploration's seed (given by dqnlib).
        n_actions: Given by dqnlib; unused.
        eps_start: epsilon at step 0.
        eps_end: epsilon from ``eps_steps`` on.
        eps_steps: Env steps of the linear decay.
        random_episode_every: Every k-th episode fully random; None (or 0): none.
    """
    del n_actions  # epsilon-greedy learns the count from the Q-values
    episodes = RandomEpisodes(random_episode_every) if random_episode_every else None
    return EpsilonGreedy(Linear(eps_start, eps_end, eps_steps), seed=seed, random_episodes=episodes)


def cql_rule(alpha: float = 1.0, target: str = "double", loss: str = "huber") -> CQLRule:
    """Discrete CQL on the TD rule with a registered target rule and loss.

    Args:
        alpha: The logsumexp penalty's weight (>= 0).
        target: A registered target name ("double" or "dqn").
        loss: A registered loss name.

    Raises:
        RegistryError: If a name is not registered.
        ValueError: If ``alpha`` < 0.
    """
    return CQLRule(alpha, build("target", target, {}), build("loss", loss, {}))


def bcq_rule(loss: str = "huber", logit_penalty: float = 1e-2) -> BCQRule:
    """Discrete BCQ with a registered TD loss (the threshold is the ``bcq`` head's).

    Args:
        loss: A registered loss name.
        logit_penalty: The weight of the behaviour model's squared logits.

    Raises:
        RegistryError: If ``loss`` is not registered.
        ValueError: If ``logit_penalty`` < 0.
    """
    return BCQRule(build("loss", loss, {}), logit_penalty)


def rem_rule(loss: str = "huber") -> REMRule:
    """REM with a registered TD loss (the heads are the ``multi_head`` head's).

    Args:
        loss: A registered loss name.

    Raises:
        RegistryError: If ``loss`` is not registered.
    """
    return REMRule(build("loss", loss, {}))


def q_network(observation_space: gym.Space, n_actions: int, **args: Any) -> Any:
    """The built-in torso + head network (``build_q_network``'s keywords as args).

    Args:
        observation_space: The env's observation space (given by dqnlib).
        n_actions: The number of actions (given by dqnlib).
        **args: ``build_q_network``'s keyword arguments.
    """
    return build_q_network(observation_space, n_actions, **args)


register("network", "q_network", q_network)
register("rule", "td", td_rule)
register("head", "categorical", CategoricalHead)
register("head", "quantile", QuantileHead)
register("head", "implicit_quantile", ImplicitQuantileHead)
register("rule", "categorical", CategoricalRule, requires={"network.head": "categorical"})
register("rule", "quantile", QuantileRule, requires={"network.head": "quantile"})
register(
    "rule",
    "implicit_quantile",
    ImplicitQuantileRule,
    requires={"network.head": "implicit_quantile"},
)
register("rule", "munchausen", munchausen_rule)
register("rule", "lambda_return", lambda_return_rule)
register("learner", "replay", ReplaySchedule)
register("learner", "rollout", RolloutSchedule)
register("target", "dqn", DQNTarget)
register("target", "double", DoubleDQNTarget)
register("loss", "huber", functools.partial(_loss, huber_loss))
register("loss", "mse", functools.partial(_loss, mse_loss))
register("sampler", "uniform", UniformSampler)
register("sampler", "prioritized", prioritized)
register("route", "terminated", lambda: route_terminated)
register("route", "flag", route_flag)
register("exploration", "epsilon_greedy", epsilon_greedy)
# offline rules and their heads (issue 36)
register("head", "multi_head", MultiHead)
register("head", "bcq", BCQHead)
register("rule", "cql", cql_rule)
register("rule", "quantile_cql", QuantileCQLRule, requires={"network.head": "quantile"})
register("rule", "bc", BehaviourCloningRule)
register("rule", "bcq", bcq_rule, requires={"network.head": "bcq"})
register("rule", "rem", rem_rule, requires={"network.head": "multi_head"})
register("route", "none", lambda: route_none)  # a dataset's partition: nothing online
