"""Update rules beyond the TD rule: distributional (C51, QR-DQN, IQN), Munchausen, and the
lambda-return regression PQN learns with. Each is a ``dqnlib.update_rule.UpdateRule``."""

from dqnlib.rules.categorical import CategoricalRule
from dqnlib.rules.lambda_return import LambdaReturnRule
from dqnlib.rules.munchausen import MunchausenRule
from dqnlib.rules.quantile import ImplicitQuantileRule, QuantileRule

__all__ = [
    "CategoricalRule",
    "ImplicitQuantileRule",
    "LambdaReturnRule",
    "MunchausenRule",
    "QuantileRule",
]
