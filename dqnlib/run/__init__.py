"""A run on disk: its directory's files and logs, its lock, checkpoints, and resuming it.

- ``log``: the CSV logs (episodes, updates, eval, events) and their cut-back on resume;
- ``files``: config.json, the network record and the checkpoints a trainer writes;
- ``lock``: ``RUN_DIR/.lock``, one training process per directory;
- ``checkpoint`` and ``serialization``: atomic, code-free state files;
- ``outputs``: what a run leaves when it ends (model.pt, the plot, summary.json) and the
  best evaluated networks (model_best.pt);
- ``resume``: a saved config read back and a trainer continued from its newest checkpoint;
- ``faults``: fault injection points for the crash tests.
"""
