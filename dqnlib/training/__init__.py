"""The training loop and what hangs on it.

- ``trainer``: ``Trainer`` (collect, learn, log) and the replay learner's schedule;
- ``rollout``: the rollout learner (PQN);
- ``callbacks``: evaluation, early stopping and checkpoints on the loop's hooks;
- ``divergence``: the divergence guard (stop, or roll back and lower the learning rate).
"""
