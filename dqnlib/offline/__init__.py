"""Offline (batch) DQN: Minari datasets in and out, and a dataset as a trainer's source.

- ``dataset``: a local Minari dataset by id or path read into episodes, its spaces checked
  against the env's, and its n-step transitions handed to a replay;
- ``record``: a trained run's policy (with epsilon) recorded into a Minari dataset, with the
  run's provenance in its metadata (``dqnlib dataset``);
- ``source``: ``DatasetSource``, what the one trainer runs over in an offline run: each step
  is one gradient step on the dataset;
- ``build``: an offline run's trainer, complete (``dqnlib.build_trainer`` picks it when
  ``offline.dataset`` is set).

The rules that learn from datasets (CQL, BC, BCQ, REM) are update rules like any other
(``dqnlib.rules.conservative``, ``dqnlib.rules.offline``).
"""
