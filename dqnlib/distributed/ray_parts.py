"""The processes of a Ray run: an actor (the library's ``ApeXActor``) and a replay shard (a
``ReplayShard``), each a Ray actor of its own, and the learner's client of a remote shard."""

from __future__ import annotations

import copy
import dataclasses
import os
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from dqnlib.config import Config
from dqnlib.distributed.actor import ApeXActor
from dqnlib.distributed.blocks import Block
from dqnlib.distributed.layout import Layout
from dqnlib.distributed.shard import ReplayShard
from dqnlib.episodes import EpisodeRecord
from dqnlib.registry.imports import import_user_module
from dqnlib.replay.batch import Batch
from dqnlib.replay.protocol import Replay

#: A restarted actor (or one resumed) acts on env seeds ``INCARNATION_SEED_STRIDE`` further
#: on for each restart, so that it does not replay the episodes of its earlier life.
INCARNATION_SEED_STRIDE = 104_729


class ShardLostError(RuntimeError):
    """A replay shard's process died (the shard restarts empty)."""

    def __init__(self, shard: int) -> None:
        super().__init__(f"replay shard {shard} died")
        self.shard = shard


@dataclass
class BlockHeader:
    """What the learner's process reads of a block (the transitions go to the shard).

    Args:
        actor: The 0-based index of the actor that made the block.
        rows: Transitions in the block.
        env_steps: Env steps the actor took for the block, summed over its envs.
        episodes: The episodes that ended while it was collected (the block goes without them).
        weights_version: The learner's update count of the weights the actor acted with.
        max_abs_reward: The largest |reward| of the block's env steps.
    """

    actor: int
    rows: int
    env_steps: int
    episodes: list[EpisodeRecord]
    weights_version: int
    max_abs_reward: float


@dataclass(frozen=True)
class ProcessSetup:
    """What a Ray actor's fresh process needs before it builds anything: one torch thread,
    the driver's working directory, and the user's modules (``--import``) imported, so that
    the envs and parts they register can be named there too.

    Args:
        imports: The modules, as ``config.imports`` names them (``.py`` files or dotted names).
        cwd: The driver's working directory (relative paths resolve from it).
    """

    imports: tuple[str, ...] = ()
    cwd: str = ""

    @classmethod
    def here(cls, imports: Sequence[str]) -> ProcessSetup:
        """The setup of this (the driver's) process for ``imports``.

        Args:
            imports: ``config.imports``.

        Returns:
            The setup.
        """
        return cls(tuple(imports), os.getcwd())

    def apply(self) -> None:
        """Set this process up (in the Ray actor's process)."""
        torch.set_num_threads(1)
        if self.cwd and os.path.isdir(self.cwd):
            os.chdir(self.cwd)
        for module in self.imports:
            import_user_module(module)


class ActorProcess:
    """A Ray actor around ``ApeXActor(config, **kwargs)``.

    Args:
        config: The run's config (the layout's).
        kwargs: ``ApeXActor``'s other arguments (``Layout.actor_kwargs``).
        setup: How to set the process up first; None: ``ProcessSetup()`` (one thread only).
        incarnation: The actor's life (0: its first): its seeds move on by
            ``INCARNATION_SEED_STRIDE`` per life.
    """

    def __init__(
        self,
        config: Config,
        kwargs: dict[str, Any],
        setup: ProcessSetup | None = None,
        incarnation: int = 0,
    ) -> None:
        (setup or ProcessSetup()).apply()
        self.config, self.kwargs = config, kwargs
        self.actor = self._build(incarnation)

    def _build(self, incarnation: int) -> ApeXActor:
        config = copy.deepcopy(self.config)
        config.seed += INCARNATION_SEED_STRIDE * incarnation
        return ApeXActor(config, **self.kwargs)

    def restart(self, incarnation: int) -> int:
        """Start again with the env seeds of ``incarnation``; returns the process id.

        Args:
            incarnation: The new life's number (see the class).

        Returns:
            The process id.
        """
        self.actor.close()
        self.actor = self._build(incarnation)
        return os.getpid()

    def pid(self) -> int:
        """The process id (what a test kills)."""
        return os.getpid()

    def set_weights(self, weights: dict[str, Any], version: int) -> None:
        """Act with the learner's weights of update ``version``.

        Args:
            weights: ``ShardedLearner.weights()``, as the object store hands it out.
            version: The learner's update count the weights are of.
        """
        self.actor.set_weights(weights, version)

    def collect(self) -> tuple[BlockHeader, Block]:
        """The next block (it ends early at an episode's end, so that no finished episode
        is lost with the process), and its header for the learner's process."""
        block = self.actor.collect(until_episode_end=True)
        header = BlockHeader(
            block.actor,
            len(block),
            block.env_steps,
            block.episodes,
            block.weights_version,
            block.max_abs_reward,
        )
        return header, dataclasses.replace(block, episodes=[])


class ShardProcess:
    """A Ray actor around a ``ReplayShard`` of ``build()``'s replay. Each life of the
    process has its own ``generation``: priorities computed on rows of an earlier life (the
    process died and restarted empty) are ignored.

    Args:
        build: Makes the replay to hold; picklable, called in the shard's process.
        setup: How to set the process up first; None: ``ProcessSetup()`` (one thread only).
    """

    def __init__(self, build: Callable[[], Replay], setup: ProcessSetup | None = None) -> None:
        (setup or ProcessSetup()).apply()
        self.shard = ReplayShard(build())
        self.generation = uuid.uuid4().hex

    def pid(self) -> int:
        """The process id."""
        return os.getpid()

    def add(self, block: Block) -> tuple[int, str]:
        """Store ``block``; the shard's size and generation after it.

        Args:
            block: An actor's block (without its episodes, which the learner's process got).

        Returns:
            The transitions the shard holds, and its generation.
        """
        self.shard.add(block)
        return len(self.shard), self.generation

    def sample(self, count: int, step: int) -> tuple[Batch, str]:
        """``count`` rows, and the generation their indices belong to.

        Args:
            count: Rows to draw.
            step: The env step (a prioritized sampler's beta schedule reads it).

        Returns:
            The batch, and the shard's generation.
        """
        return self.shard.sample(count, step), self.generation

    def update_priorities(
        self, indices: np.ndarray, td_errors: np.ndarray, generation: str
    ) -> None:
        """New priorities for rows of this life (rows of an earlier life are ignored).

        Args:
            indices: Rows of a batch this shard gave (``Batch.indices``).
            td_errors: Per-row TD errors; their absolute values are the priorities.
            generation: The generation ``sample`` gave with that batch; another than the
                shard's current one: ignored.
        """
        if generation == self.generation:
            self.shard.update_priorities(indices, td_errors)

    def uses_priorities(self) -> bool:
        """Whether the replay prioritizes."""
        return self.shard.uses_priorities

    def state_dict(self) -> dict[str, Any]:
        """The shard's state (the replay and its counters)."""
        return self.shard.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> tuple[int, str]:
        """Restore ``state_dict()``; the size and generation after it.

        Args:
            state: What ``state_dict()`` returned (of this life or an earlier one).

        Returns:
            The transitions the shard holds, and its new generation (priorities of batches
                drawn before are ignored).
        """
        self.shard.load_state_dict(state)
        self.generation = uuid.uuid4().hex
        return len(self.shard), self.generation


def writable(batch: Batch) -> Batch:
    """``batch`` with its arrays writable (Ray hands them out read-only, from shared
    memory; torch warns on those).

    Args:
        batch: A batch as ``ray.get`` returns it.

    Returns:
        A new batch: each read-only array copied, the other fields as they are.
    """

    def own(array: Any) -> Any:
        if isinstance(array, dict):  # extras: arrays by name
            return {name: own(value) for name, value in array.items()}
        if not isinstance(array, np.ndarray) or array.flags.writeable:
            return array
        return np.array(array)

    return Batch(*(own(getattr(batch, f.name)) for f in dataclasses.fields(batch)))


class RemoteShard:
    """The learner's view of shard ``index`` in another process: its last known size, and
    requests whose answers are fetched when the learner needs them.

    Args:
        handle: The Ray actor handle of the ``ShardProcess``.
        index: The shard's 0-based index (what ``ShardLostError`` names).
        uses_priorities: Whether the shard's replay prioritizes.
    """

    def __init__(self, handle: Any, index: int, uses_priorities: bool) -> None:
        self.handle, self.index, self.uses_priorities = handle, index, uses_priorities
        self.size = 0
        self.generation = ""
        """The life of the shard process the latest batch came from."""

    def __len__(self) -> int:
        return self.size

    def lost(self) -> None:
        """The process died: it restarts empty."""
        self.size = 0

    def request(self, count: int, step: int) -> Callable[[], Batch]:
        """Ask for ``count`` rows now; the function waits for them (``ShardLostError`` if the
        shard died).

        Args:
            count: Rows to draw.
            step: The env step (a prioritized sampler's beta schedule reads it).

        Returns:
            A function that waits for the batch and returns it writable; it raises
                ``ShardLostError`` if the shard's process died.
        """
        import ray

        ref = self.handle.sample.remote(count, step)

        def fetch() -> Batch:
            try:
                batch, generation = ray.get(ref)
            except ray.exceptions.RayActorError:
                raise ShardLostError(self.index) from None
            self.generation = generation
            return writable(batch)

        return fetch

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Send new priorities for rows of the latest batch (not awaited).

        Args:
            indices: Rows of the latest batch fetched from this shard (``Batch.indices``).
            td_errors: Per-row TD errors; their absolute values are the priorities.
        """
        self.handle.update_priorities.remote(indices, td_errors, self.generation)


def ping(handle: Any, timeout: float = 120.0) -> tuple[int | None, str]:
    """The process id of a Ray actor, waiting while Ray restarts it; None (and why) once it
    is dead for good or does not answer within ``timeout`` seconds.

    Args:
        handle: The Ray actor (an ``ActorProcess`` or ``ShardProcess``).
        timeout: Seconds to wait in all.

    Returns:
        The process id or None, and a word on why not.
    """
    import ray

    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None, f"no answer within {timeout:.0f} s"
        try:
            return int(ray.get(handle.pid.remote(), timeout=left)), ""
        except ray.exceptions.ActorUnavailableError:
            time.sleep(0.2)  # restarting
        except ray.exceptions.GetTimeoutError:
            return None, f"no answer within {timeout:.0f} s"
        except ray.exceptions.RayActorError as err:
            return None, type(err).__name__


class ShardReplayBuild:
    """Builds shard ``index``'s replay in the shard's process (picklable).

    Args:
        layout: The run's layout (its config, spaces and settings).
        index: The shard's 0-based index (its replay's seed follows from it).
    """

    def __init__(self, layout: Layout, index: int) -> None:
        self.layout, self.index = layout, index

    def __call__(self) -> Any:
        return self.layout.replay(self.index)
