"""A custom partition router: keep CartPole's near-failure states in their own memory."""

import numpy as np

from dqnlib.replay import (
    NStepInlet,
    Partition,
    PartitionedReplay,
    ReplayBuffer,
    route_terminated,
)

ANGLE_LIMIT = 0.2095  # CartPole fails beyond 12 degrees


def route_near_failure(transitions):
    """A route is a predicate over the stored n-step transitions (a dict of arrays with
    obs, action, reward, discount, next_obs, terminated, ...): True routes it here."""
    angle = np.abs(transitions["next_obs"][:, 2])
    return (angle > 0.75 * ANGLE_LIMIT) & ~transitions["terminated"]


if __name__ == "__main__":
    replay = PartitionedReplay(
        ReplayBuffer(10_000, (4,), np.float32, seed=0),
        [
            Partition("failure", capacity=500, share=8, route=route_terminated),
            Partition("near_failure", capacity=1_000, share=0.25, route=route_near_failure),
        ],
        seed=0,
    )
    inlet, rng = NStepInlet(replay, num_envs=2), np.random.default_rng(0)
    for t in range(400):  # two envs of fake CartPole steps; env 0 fails every 50 steps
        obs = rng.normal(0, 0.05, (2, 4)).astype(np.float32)
        next_obs = obs.copy()
        next_obs[:, 2] = rng.uniform(-0.2, 0.2, 2)
        terminated = np.array([t % 50 == 49, False])
        inlet.add(obs, rng.integers(0, 2, 2), np.ones(2), next_obs, terminated, np.zeros(2, bool))

    levels = replay.fill_levels()
    print(levels)
    assert levels["failure"] == 8 and sum(levels.values()) == 800  # every transition went one place
    batch = replay.sample(64)
    terminal_rows = int((batch.discount == 0).sum())
    near_rows = int((np.abs(batch.next_obs[:, 2]) > 0.75 * ANGLE_LIMIT).sum())
    assert terminal_rows >= 8 and near_rows >= 16  # each partition's guaranteed share of the batch
    print(f"batch of 64: {terminal_rows} failures, {near_rows} near-failures")
