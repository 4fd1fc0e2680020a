"""Argument checks shared by the network modules."""

import numbers


def check_positive(name: str, value: int) -> None:
    """Raise ValueError unless `value` is an integer >= 1 (Python or numpy)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
