"""Suite budgets: how many rounds and operations each comparison runs."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Budget:
    """Sizes for one suite. Counts are per timed trial; `rounds` is the number of A B A B rounds."""

    rounds: int
    replay_capacity: int
    replay_adds: int
    replay_samples: int
    scaling_capacities: tuple[int, ...]
    updates: int
    solve_seeds: int
    solve_steps: int
    eval_every: int = 1_000
    eval_episodes: int = 10
    solve_threshold: float = 475.0
    collect_steps: int = 20_000
    vector_envs: tuple[int, ...] = (8, 32)
    atari_envs: int = 8
    pick_envs: int = 2
    acting_calls: int = 5_000
    compile_update: bool = True  # the torch.compile floor (tens of seconds to compile)
    distributed_steps: int = 8_000
    distributed_actors: tuple[int, ...] = (1, 2, 4)  # Ray actors; () leaves the group out
    sequence_fill: int = 5_000  # steps in each replay of sequence_learn; 0 leaves it out


SUITES: dict[str, Budget] = {
    # quick: < 10 minutes on 2 cores with every peer installed.
    "quick": Budget(
        rounds=5,
        replay_capacity=100_000,
        replay_adds=20_000,
        replay_samples=2_000,
        scaling_capacities=(10_000, 100_000, 1_000_000),
        updates=300,
        solve_seeds=1,
        solve_steps=50_000,
    ),
    "full": Budget(
        rounds=9,
        replay_capacity=100_000,
        replay_adds=50_000,
        replay_samples=5_000,
        scaling_capacities=(10_000, 30_000, 100_000, 300_000, 1_000_000),
        updates=1_000,
        solve_seeds=5,
        solve_steps=50_000,
    ),
    # smoke: only checks that the harness runs (the test suite uses it); its numbers mean nothing.
    "smoke": Budget(
        rounds=2,
        replay_capacity=2_000,
        replay_adds=300,
        replay_samples=30,
        scaling_capacities=(1_000, 2_000),
        updates=5,
        solve_seeds=1,
        solve_steps=300,
        eval_every=100,
        eval_episodes=1,
        collect_steps=200,
        vector_envs=(2,),
        atari_envs=0,
        pick_envs=0,
        acting_calls=50,
        compile_update=False,
        distributed_actors=(),
        sequence_fill=0,
    ),
}
