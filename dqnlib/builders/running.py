"""What a run needs around its agent: the collector, the configured callbacks, and the
process-wide CPU settings."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch
from threadpoolctl import threadpool_limits

from dqnlib.builders.named import build_named
from dqnlib.builders.replay import flag_infos
from dqnlib.collector import Collector
from dqnlib.config import Config, ConfigError
from dqnlib.envs.make import make_env
from dqnlib.replay.sequence_partitions import PartitionedSequenceReplay
from dqnlib.replay.sequence_replay import SequenceReplay
from dqnlib.training.callbacks import Callback, EarlyStopping, EvalCallback
from dqnlib.training.divergence import DivergenceGuard


def default_callbacks(
    config: Config, on_best: Callable[[Any, Any], None] | None = None
) -> list[Callback]:
    """Divergence guard, evaluation, early stopping and registered callbacks as configured.

    Args:
        config: The run's config.
        on_best: Given to the evaluation (``EvalCallback``), when ``eval.keep_best`` is on and
            no early stop is set: called at every new best evaluation. None: nothing.

    Returns:
        The callbacks, in that order.

    Raises:
        ConfigError: If early stopping counts evaluations but evaluation is off, or a callback name
            is unknown.
    """
    callbacks: list[Callback] = []
    if config.divergence.action != "off":
        callbacks.append(DivergenceGuard(config.returns.gamma, config.divergence))
    if config.eval.every_steps > 0:
        callbacks.append(
            EvalCallback(
                lambda: make_env(config.env_id, **config.env_kwargs),
                config.eval.every_steps,
                config.eval.episodes,
                seed=config.seed + 1_000_000,
                frozen_backoff=config.eval.frozen_backoff,
                on_best=on_best if keeps_best(config) else None,
            )
        )
    es = config.early_stop
    if es.threshold is not None:
        if es.source == "eval" and config.eval.every_steps == 0:
            raise ConfigError(
                "early_stop.source is 'eval' but eval.every_steps is 0 (no evaluation)"
            )
        callbacks.append(EarlyStopping(es.threshold, es.times_in_a_row, es.source, es.action))
    for i, spec in enumerate(config.callbacks):
        callbacks.append(build_named("callback", spec, f"callbacks[{i}]"))
    return callbacks


def keeps_best(config: Config) -> bool:
    """Whether a run keeps its best evaluated networks: evaluation on, ``eval.keep_best``, and
    no early stop (which keeps a solved policy itself).

    Args:
        config: The run's config.
    """
    e = config.eval
    return e.every_steps > 0 and e.keep_best and config.early_stop.threshold is None


def build_collector(config: Config, env: gym.vector.VectorEnv, agent: Any, sink: Any) -> Collector:
    """A collector of ``env`` into ``sink`` with the config's n-step, keys, flags and checks
    (one-step transitions into a ``SequenceReplay``, which sums n steps inside sequences).

    Args:
        config: The run's config.
        env: The vector env (autoreset disabled).
        agent: The actor.
        sink: Where transitions go (the agent's replay).

    Returns:
        The collector (seeded with ``config.seed``).
    """
    uses_keys = any(p.route.name == "key" for p in config.replay.partitions)
    sequences = isinstance(sink, (SequenceReplay, PartitionedSequenceReplay)) or (
        getattr(config.network, "recurrent", None) is not None  # an actor's block sink too
    )  # a sequence replay sums its n-step returns inside sequences
    return Collector(
        env,
        agent,
        sink,
        n_step=1 if sequences else config.returns.n_step,
        gamma=config.returns.gamma,
        key_info=config.replay.key_info if uses_keys else None,
        flag_infos=flag_infos(config),
        nonfinite=config.train.nonfinite,
        seed=config.seed,
    )


def apply_cpu_settings(config: Config) -> None:
    """Set torch's and numpy's BLAS thread counts and denormal flushing for this process, as
    ``config`` says.

    Process-wide by nature (they are thread flags of the CPU and of the libraries' pools), so
    they are applied where a process starts training, never inside the agent or replay.

    Args:
        config: The config (``torch_threads``, ``flush_denormal``).
    """
    if config.torch_threads is not None:
        torch.set_num_threads(config.torch_threads)
        threadpool_limits(config.torch_threads, user_api="blas")
    if config.flush_denormal:
        torch.set_flush_denormal(True)
