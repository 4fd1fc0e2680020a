"""Update rules, each a ``dqnlib.update_rule.UpdateRule``: the TD rule (DQN, Double DQN),
distributional (C51, QR-DQN, IQN), Munchausen, and the lambda-return regression PQN learns
with. Their math is the pure functions of ``dqnlib.math``."""

from dqnlib.rules.categorical import CategoricalRule
from dqnlib.rules.lambda_return import LambdaReturnRule
from dqnlib.rules.munchausen import MunchausenRule
from dqnlib.rules.quantile import ImplicitQuantileRule, QuantileRule
from dqnlib.rules.td import TDRule

__all__ = [
    "CategoricalRule",
    "ImplicitQuantileRule",
    "LambdaReturnRule",
    "MunchausenRule",
    "QuantileRule",
    "TDRule",
]
