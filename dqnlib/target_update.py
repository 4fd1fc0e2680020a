"""Target-network updates: hard copies and Polyak averaging, and "every N updates" rules."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

TargetUpdater = Callable[[int, nn.Module, nn.Module], bool]
"""``updater(num_updates, target, online) -> bool``: update ``target`` from ``online`` when
due (counted after the update); returns whether it did."""


def _tensors(module: nn.Module) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Parameters and buffers in one traversal (cheaper than .parameters() + .buffers()).

    dict.fromkeys drops tied tensors so that each is updated once.
    """
    params: list[torch.Tensor] = []
    buffers: list[torch.Tensor] = []
    for m in module.modules():
        params += [p for p in m._parameters.values() if p is not None]
        buffers += [b for b in m._buffers.values() if b is not None]
    return list(dict.fromkeys(params)), list(dict.fromkeys(buffers))


def _paired(target: nn.Module, online: nn.Module) -> tuple[list[torch.Tensor], ...]:
    t_params, t_buffers = _tensors(target)
    o_params, o_buffers = _tensors(online)
    if len(t_params) != len(o_params) or len(t_buffers) != len(o_buffers):
        raise ValueError(
            "target and online must have the same parameters and buffers: a replaced network "
            "needs a new agent (build_trainer(config, network=...) builds it with its optimizer)"
        )
    # The target network is frozen; a trainable target with a frozen online means the two
    # were passed the wrong way round, which would overwrite the online network.
    if t_params and t_params[0].requires_grad and not o_params[0].requires_grad:
        raise ValueError("target and online look swapped: the order is (target, online)")
    return t_params, o_params, t_buffers, o_buffers


@torch.no_grad()
def hard_update(target: nn.Module, online: nn.Module) -> None:
    """Copy every parameter and buffer of `online` into `target`.

    Args:
        target: The network written to.
        online: The network copied.

    Raises:
        ValueError: If the two differ in parameters or buffers, or look swapped.
    """
    t_params, o_params, t_buffers, o_buffers = _paired(target, online)
    torch._foreach_copy_(t_params + t_buffers, o_params + o_buffers)


@torch.no_grad()
def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """target <- (1 - tau) * target + tau * online for parameters; buffers are copied.

    Args:
        target: The network written to.
        online: The network averaged in.
        tau: The rate, in (0, 1] (1 copies).

    Raises:
        ValueError: If the two differ in parameters or buffers, or look swapped.
    """
    t_params, o_params, t_buffers, o_buffers = _paired(target, online)
    if t_params:
        torch._foreach_lerp_(t_params, o_params, tau)
    if t_buffers:
        torch._foreach_copy_(t_buffers, o_buffers)


def _check_period(period: int) -> None:
    if isinstance(period, bool) or not isinstance(period, int) or period < 1:
        raise ValueError(f"period must be an int >= 1, got {period!r}")


@dataclass(frozen=True)
class HardUpdate:
    """Copy online into target when num_updates % period == 0 (counted after the update).

    Called as ``updater(num_updates, target, online)``, the order of ``hard_update``.

    Args:
        period: Updates between copies (an int >= 1).

    Raises:
        ValueError: If ``period`` is not an int >= 1.
    """

    period: int

    def __post_init__(self) -> None:
        _check_period(self.period)

    def __call__(self, num_updates: int, target: nn.Module, online: nn.Module) -> bool:
        if num_updates % self.period:
            return False
        hard_update(target, online)
        return True


@dataclass(frozen=True)
class PolyakUpdate:
    """Polyak-average online into target with rate tau when num_updates % period == 0.

    Called as ``updater(num_updates, target, online)``, the order of ``polyak_update``.

    Args:
        tau: The averaging rate, in (0, 1].
        period: Updates between averagings (an int >= 1); default every update.

    Raises:
        ValueError: If ``tau`` or ``period`` is out of range.
    """

    tau: float
    period: int = 1

    def __post_init__(self) -> None:
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau!r}")
        _check_period(self.period)

    def __call__(self, num_updates: int, target: nn.Module, online: nn.Module) -> bool:
        if num_updates % self.period:
            return False
        polyak_update(target, online, self.tau)
        return True
