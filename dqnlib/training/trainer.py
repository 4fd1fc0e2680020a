"""The training loop, written once: a source steps envs, an update schedule turns what was
collected into the agent's gradient steps, callbacks watch, the run's logs record.

The source is a ``Collector`` (one process: the schedule learns from the replay it fills)
or a distributed run (``dqnlib.distributed.DistributedSource``: its learner learns inside
each round, so there is no schedule). Every loop setting (``TrainConfig``), callback and
log acts the same over either.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
from tqdm import tqdm

from dqnlib._moved import moved_name
from dqnlib.agents import DQNAgent, UpdateStats
from dqnlib.config import Config, TrainConfig
from dqnlib.episodes import EpisodeRecord
from dqnlib.replay import Replay
from dqnlib.run.log import RunLogger
from dqnlib.run.signals import Interrupted
from dqnlib.training.hooks import EvalResult, TrainerCallback, crossed
from dqnlib.training.source import Source
from dqnlib.training.state import STATE_VERSION, TrainState, current_layout
from dqnlib.training.updates import ReplaySchedule, UpdateSchedule


class Trainer:
    """Runs ``source`` for ``settings.total_steps`` env steps while ``schedule`` turns what it
    collected into ``agent``'s gradient steps; ``run()`` may be called again to continue.

    ``replay`` defaults to ``agent.replay`` (which ``agent.update()`` samples from);
    ``schedule`` (default ``ReplaySchedule(settings)``: updates on ``settings``' schedule)
    decides when and how the collected transitions become gradient steps. A source that
    learns itself (``source.learns``: a distributed run) takes no schedule and no replay.

    Args:
        agent: The agent that acts and learns.
        source: What steps the envs: a ``Collector`` into ``replay``, or a distributed run.
        settings: The loop's schedule.
        replay: The memory the collector fills; None: ``agent.replay``.
        schedule: When and how collected transitions become gradient steps; None:
            ``ReplaySchedule(settings)`` (none for a source that learns itself).
        callbacks: Hooks called during the run (each with the ``TrainerCallback`` methods).
        logger: Where the CSV logs go; None: no logs.
        progress: Whether to show a progress bar; None: when stderr is a terminal.
        config: The resolved ``Config`` the trainer runs (``dqnlib.build_trainer`` passes it);
            None for a trainer put together by hand.
        finish: Called with the trainer when ``run()`` ends, after the callbacks; its result is
            ``outputs`` (``build_trainer`` with a run directory: model.pt, the plot and
            summary.json, ``dqnlib.run.outputs.finish_run``). None: nothing.
        eval_columns: More eval.csv columns from each evaluation (an offline run's
            ``normalized_return``, from its dataset's reference scores); None: none.

    Raises:
        TypeError: If ``source`` lacks the ``Source`` methods, or ``schedule`` or a callback
            lacks its methods.
        ValueError: If a collector's trainer has no replay, or a source that learns itself is
            given a schedule.
    """

    def __init__(
        self,
        agent: DQNAgent,
        source: Source,
        settings: TrainConfig,
        *,
        replay: Replay | None = None,
        schedule: UpdateSchedule | None = None,
        callbacks: Sequence[TrainerCallback] = (),
        logger: RunLogger | None = None,
        progress: bool | None = None,
        config: Config | None = None,
        finish: Callable[[Trainer], Any] | None = None,
        eval_columns: Callable[[EvalResult], dict[str, float]] | None = None,
    ) -> None:
        if not isinstance(source, Source):
            raise TypeError(f"source {type(source).__name__} lacks the Source methods")
        self.agent = agent
        self.source = source
        self.settings = settings
        self.replay = agent.replay if replay is None else replay
        if source.learns:
            if schedule is not None:
                raise ValueError("a source that learns itself takes no update schedule")
            self.schedule: UpdateSchedule | None = None
        else:
            if self.replay is None:
                raise ValueError("the trainer needs a replay: give one to the agent or the trainer")
            self.schedule = ReplaySchedule(settings) if schedule is None else schedule
            if not isinstance(self.schedule, UpdateSchedule):
                raise TypeError(f"schedule {self.schedule!r} lacks the UpdateSchedule methods")
        self.callbacks = list(callbacks)
        for callback in self.callbacks:
            if not isinstance(callback, TrainerCallback):
                raise TypeError(
                    f"callback {callback!r} lacks the TrainerCallback hooks: subclass "
                    "dqnlib.training.callbacks.Callback"
                )
        self.logger = logger
        self.progress = sys.stderr.isatty() if progress is None else progress
        self.config = config
        """The resolved ``Config`` when built by ``dqnlib.build_trainer`` (else None)."""
        self.state = TrainState()
        self.last_stats: UpdateStats | None = None
        """Stats of the latest logged update (every ``log_every_updates``), for callbacks."""
        self.last_max_abs_reward = 0.0
        """The largest |reward| of the latest step (kept transitions only)."""
        self.finish = finish
        self.eval_columns = eval_columns
        self.outputs: Any = None
        """What ``finish`` returned at the end of the latest ``run()`` (None before)."""
        self._interrupt: int | None = None

    @property
    def collector(self) -> Source:
        """The source (its 0.2 name: callbacks read ``trainer.collector.num_envs``)."""
        return self.source

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The source's vector env."""
        return self.source.env

    # ------------------------------------------------------------------- loop
    def run(self) -> TrainState:
        """Train until ``total_steps`` transitions or a callback stops the run.

        Returns:
            The run's counters.

        Raises:
            Interrupted: After ``interrupt(signum)``, at the end of the step then running (its
                callbacks called, the logs flushed): where the checkpoint callback saves, so
                a checkpoint may be taken then.
        """
        s, state, source, schedule = self.settings, self.state, self.source, self.schedule
        source.start()
        for callback in self.callbacks:
            callback.on_training_start(self)
        bar = tqdm(total=s.total_steps, initial=state.step, disable=not self.progress, unit="step")
        clock = time.perf_counter()
        while state.step < s.total_steps and not state.stop:
            if source.learns:
                source.learning = state.learning
            outcome = source.step()
            self._report(outcome.events, outcome.rows)
            if outcome.stop_reason is not None:
                state.stop, state.stop_reason = True, outcome.stop_reason
            previous_step = state.step
            state.step, state.dropped = source.step_count, source.dropped
            state.max_abs_reward = max(state.max_abs_reward, outcome.max_abs_reward)
            self.last_max_abs_reward = outcome.max_abs_reward
            for stats in outcome.updates:
                self.record_update(stats)
            levels = self._fill_levels() if outcome.episodes and not source.learns else {}
            for record in outcome.episodes:  # with the replay's fill levels after the step
                self._episode_end(dataclasses.replace(record, extra={**record.extra, **levels}))
            if state.learning and schedule is not None:
                self.agent.schedule_learning_rate(state.step)
                for stats in schedule.learn(state.step, self.agent, self.replay):
                    self.record_update(stats)
            state.train_seconds += time.perf_counter() - clock
            for callback in self.callbacks:
                callback.on_step(self)
            clock = time.perf_counter()
            if self._interrupt is not None:
                bar.close()
                self._stop_here(self._interrupt)
            if outcome.episodes:
                source.reset_finished()
            if self.progress and crossed(previous_step, state.step, 1000):
                bar.update(state.step - bar.n)
                epsilon = self.agent.epsilon(state.step)
                bar.set_postfix(episodes=state.episodes, eps=f"{epsilon:.3f}")
        state.train_seconds += time.perf_counter() - clock
        bar.close()
        self._report((), source.final_rows())
        for callback in self.callbacks:
            callback.on_training_end(self)
        if self.logger is not None:
            self.logger.flush()
        if self.finish is not None:
            self.outputs = self.finish(self)
        return state

    def interrupt(self, signum: int) -> None:
        """Ask the loop of ``run()`` to raise ``Interrupted(signum)`` at the end of its current
        step (safe to call from a signal handler: it only sets a flag).

        Args:
            signum: The signal that asked (e.g. ``signal.SIGINT``).
        """
        self._interrupt = signum

    def _stop_here(self, signum: int) -> None:
        """End an interrupted loop: the source's last rows logged, the logs flushed."""
        self._interrupt = None
        self._report((), self.source.final_rows())
        if self.logger is not None:
            self.logger.flush()
        raise Interrupted(signum, step=self.state.step)

    def _fill_levels(self) -> dict[str, int]:
        return {f"fill_{k}": v for k, v in self.replay.fill_levels().items()}

    def _report(self, events: Sequence[Any], rows: Sequence[Any]) -> None:
        """A source's events (events.csv, on the disk at once) and further log rows."""
        for kind, fields in events:
            self.record_event(kind, **fields)
        if events and self.logger is not None:
            self.logger.flush()  # an actor's loss is on the disk at once
        for table, row in rows:
            if self.logger is not None:
                self.logger.log(table, {"step": self.state.step, **row})

    def close(self) -> None:
        """Close the source (its envs; a distributed run's processes, and a local Ray)."""
        self.source.close()

    # ---------------------------------------------------------------- records
    def record_eval(self, result: EvalResult) -> None:
        """Log an evaluation and pass it to every callback (the event ``EvalCallback`` sends).

        Args:
            result: The evaluation.
        """
        self.state.eval_seconds += result.seconds
        if self.logger is not None:
            self.logger.log(
                "eval",
                {
                    "step": result.step,
                    "mean_return": result.mean,
                    "std_return": result.std,
                    "min_return": min(result.returns),
                    "max_return": max(result.returns),
                    "episodes": len(result.returns),
                    "train_seconds": self.state.train_seconds,
                    **(self.eval_columns(result) if self.eval_columns else {}),
                },
            )
        for callback in self.callbacks:
            callback.on_eval(self, result)

    def record_update(self, stats: UpdateStats | None) -> None:
        """Keep a logged update's stats (``last_stats``) and write its updates.csv row; None
        (an update that was not logged) does nothing.

        Args:
            stats: The update's stats, or None.
        """
        if stats is None:
            return
        self.last_stats = stats
        if self.logger is not None:
            row = {"update": stats.update, "step": self.state.step, **stats.row()}
            self.logger.log("updates", row)

    def record_event(self, kind: str, **fields: Any) -> None:
        """Write one row to events.csv (divergence, outlier rewards, resumes...).

        Args:
            kind: The event's kind (e.g. "divergence").
            **fields: Further columns of the row.
        """
        if self.logger is not None:
            self.logger.log("events", {"kind": kind, "step": self.state.step, **fields})

    def _episode_end(self, record: EpisodeRecord) -> None:
        """Number a finished episode in arrival order, log it, tell the callbacks."""
        state = self.state
        record = dataclasses.replace(record, episode=state.episodes, step=state.step)
        state.episodes += 1
        if self.logger is not None:
            row = record.row()
            row.update(wall_time=state.train_seconds, dropped=state.dropped)
            self.logger.log("episodes", row)
        for callback in self.callbacks:
            callback.on_episode_end(self, record)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue: the source (a collector's episodes, n-step windows
        and env random states; a distributed run's learner, shards and actors), the agent
        (networks, optimizer, exploration, torch's random state) and replay of a collector's
        run, the schedule's position, counters, callbacks and log positions."""
        if self.logger is not None:
            self.logger.flush()
        learns = self.source.learns
        return {
            "version": STATE_VERSION,
            "distributed": learns,
            "source": self.source.state_dict(),
            "schedule": None if self.schedule is None else self.schedule.state_dict(),
            "agent": None if learns else self.agent.state_dict(),
            "replay": None if learns else self.replay.state_dict(),
            "state": dataclasses.asdict(self.state),
            "callbacks": [callback.state_dict() for callback in self.callbacks],
            "logger": None if self.logger is None else self.logger.state_dict(),
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()`` (0.2.0's layout too); the next ``run()`` continues.

        Args:
            saved: What ``state_dict()`` returned.

        Raises:
            ValueError: If the checkpoint's layout is not one this version reads, it is of the
                other kind of run (single-process or distributed), or it holds another number
                of callbacks.
        """
        saved = current_layout(saved)
        learns = self.source.learns
        if bool(saved["distributed"]) != learns:
            kinds = ("a single-process run", "a distributed one")
            raise ValueError(f"the checkpoint is of {kinds[not learns]}, not {kinds[learns]}")
        if len(saved["callbacks"]) != len(self.callbacks):
            raise ValueError(
                f"the checkpoint holds the state of {len(saved['callbacks'])} callbacks but this "
                f"trainer has {len(self.callbacks)}: pass the same callbacks as the run had"
            )
        if not learns:
            self.agent.load_state_dict(saved["agent"])
            self.replay.load_state_dict(saved["replay"])
            self.schedule.load_state_dict(saved["schedule"])
        else:
            self.source.load_state_dict(saved["source"])
        self.state = TrainState(**saved["state"])
        if self.state.diverged or self.state.source_failed:  # a resume goes on from here
            self.state.stop, self.state.stop_reason = False, None
        for callback, state in zip(self.callbacks, saved["callbacks"], strict=True):
            callback.load_state_dict(state)
        if self.logger is not None and saved["logger"] is not None:
            self.logger.load_state_dict(saved["logger"])
        if not learns:
            self.source.load_state_dict(saved["source"])


def __getattr__(name: str) -> Any:
    """Names of 0.2 (``Learner``, ``ReplayLearner``), from where they live now."""
    return moved_name(__name__, name)
