"""Learning broken on purpose, for ``python tests/seed_check.py --broken``.

That command puts this folder first on PYTHONPATH, so every Python process of the run (the
pytest process and the CLI, experiment and Ray processes the tests start) imports this at
start-up. With ``DQNLIB_TEST_LR_ZERO`` set, every torch optimizer step runs at learning
rate 0: the networks never change, and each learning test must then fail.
"""

import os

if os.environ.get("DQNLIB_TEST_LR_ZERO"):
    from torch.optim.optimizer import register_optimizer_step_pre_hook

    def _learning_rate_zero(optimizer, args, kwargs):
        for group in optimizer.param_groups:
            group["lr"] = 0.0

    register_optimizer_step_pre_hook(_learning_rate_zero)
