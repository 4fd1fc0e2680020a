"""The pure layer: targets, losses, distributions, Munchausen terms, returns and per-action
values as tensor functions (rlax's habit). Nothing here imports the rest of dqnlib, so any
part may use it and a researcher can take it alone."""

from dqnlib.math.actions import masked, taken
from dqnlib.math.distributions import (
    categorical_projection,
    midpoint_fractions,
    quantile_huber_loss,
    quantile_target,
)
from dqnlib.math.losses import LossFn, huber_loss, mse_loss
from dqnlib.math.munchausen import Munchausen
from dqnlib.math.returns import q_lambda_returns
from dqnlib.math.targets import (
    DoubleDQNTarget,
    DQNTarget,
    FunctionTarget,
    TargetRule,
    double_dqn_target,
    dqn_target,
)

__all__ = [
    "DQNTarget",
    "DoubleDQNTarget",
    "FunctionTarget",
    "LossFn",
    "Munchausen",
    "TargetRule",
    "categorical_projection",
    "double_dqn_target",
    "dqn_target",
    "huber_loss",
    "masked",
    "midpoint_fractions",
    "mse_loss",
    "q_lambda_returns",
    "quantile_huber_loss",
    "quantile_target",
    "taken",
]
