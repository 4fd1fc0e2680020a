"""The training loop and what hangs on it.

- ``trainer``: the one ``Trainer``: a source steps envs, an update schedule learns, callbacks
  watch, the logs record;
- ``source``: the ``Source`` protocol (a ``Collector``, a distributed run);
- ``updates``: update schedules (``ReplaySchedule``) owning what is due next;
- ``rollout``: PQN's rollout buffer and ``RolloutSchedule``;
- ``state``: the run's counters and the checkpoint layout (0.2.0's read too);
- ``hooks``: the callback protocol and base; ``callbacks``: evaluation and early stopping;
  ``checkpoints``: periodic checkpoints;
- ``divergence``: the divergence guard (stop, or roll back and lower the learning rate).
"""
