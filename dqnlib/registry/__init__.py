"""Parts by name: ``dqnlib.register(kind, name, factory)`` lets a config and the CLI name them.

A factory is called with the builder's context for its kind (below) and the ``args`` of the
config's ``{"name": ..., "args": {...}}``:

- ``network``: ``factory(observation_space, n_actions, **args) -> nn.Module``
- ``head``: ``factory(in_features, n_actions, dueling=..., aggregator=..., linear=..., **args)``
  -> a distributional head (``network.head`` names it, ``network.head_args`` are its args)
- ``rule``: ``factory(**args) -> UpdateRule``
- ``target``, ``loss``: ``factory(**args)`` -> a target rule / a TD loss function
- ``sampler``: ``factory(seed=..., **args) -> Sampler``
- ``route``: ``factory(**args) -> predicate(transitions) -> bool array``
- ``exploration``: ``factory(seed=..., n_actions=..., **args) -> Exploration``
- ``callback``: ``factory(**args) -> Callback``
- ``learner``: ``factory(settings=TrainConfig, **args) -> UpdateSchedule`` (when and how the
  collected steps become gradient steps: ``replay``, ``rollout``)

A part may say what it needs of the rest of the config (``requires``, e.g. a distributional
rule its head): the config refuses a run that pairs it otherwise. Names resolve only against
modules already imported: nothing is imported because a config or
a model file names it (``dqnlib train --import MODULE`` imports a user's module).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

KINDS = (
    "network",
    "head",
    "rule",
    "target",
    "loss",
    "sampler",
    "route",
    "exploration",
    "callback",
    "learner",
)

_PARTS: dict[str, dict[str, Callable[..., Any]]] = {kind: {} for kind in KINDS}
_REQUIRES: dict[str, dict[str, dict[str, Any]]] = {kind: {} for kind in KINDS}


class RegistryError(ValueError):
    """An unknown kind, an unknown name, or a name registered twice."""


def _check_kind(kind: str) -> None:
    if kind not in _PARTS:
        raise RegistryError(f"unknown part kind {kind!r} (kinds: {', '.join(KINDS)})")


def register(
    kind: str,
    name: str,
    factory: Callable[..., Any] | None = None,
    *,
    replace: bool = False,
    requires: dict[str, Any] | None = None,
) -> Any:
    """Register ``factory`` as ``name`` of ``kind``; without ``factory``, a decorator.

    Registering a taken name raises unless ``replace`` (the same factory again is a no-op).

    Args:
        kind: One of ``KINDS``.
        name: A non-empty name without ':'.
        factory: The factory (see the module docstring for its call); None: return a decorator that
            registers the function it decorates.
        replace: Whether a taken name may be given another factory.
        requires: Config keys and the values this part needs there (e.g.
            ``{"network.head": "categorical"}`` for C51's rule); None: nothing.

    Returns:
        ``factory``, or the decorator when ``factory`` is None.

    Raises:
        RegistryError: If ``kind`` or ``name`` is invalid, the factory is not callable, or the name
            is taken (without ``replace``).
    """
    _check_kind(kind)
    if not isinstance(name, str) or not name or ":" in name:
        raise RegistryError(f"a part name must be a non-empty string without ':', got {name!r}")

    def add(fn: Callable[..., Any]) -> Callable[..., Any]:
        if not callable(fn):
            raise RegistryError(f"the factory of {kind} {name!r} must be callable, got {fn!r}")
        known = _PARTS[kind].get(name)
        if known is not None and known is not fn and not replace:
            raise RegistryError(
                f"{kind} {name!r} is already registered (by {origin(known)}); "
                "pass replace=True to override it"
            )
        _PARTS[kind][name] = fn
        _REQUIRES[kind][name] = dict(requires or {})
        return fn

    return add if factory is None else add(factory)


def lookup(kind: str, name: str) -> Callable[..., Any]:
    """The factory registered as ``name``; an error naming the registered ones otherwise.

    Args:
        kind: One of ``KINDS``.
        name: The registered name.

    Returns:
        The factory.

    Raises:
        RegistryError: If ``kind`` or ``name`` is unknown.
    """
    _check_kind(kind)
    factory = _PARTS[kind].get(name)
    if factory is None:
        raise RegistryError(
            f"unknown {kind} {name!r} (registered: {', '.join(sorted(_PARTS[kind])) or 'none'}); "
            "a part of your own must be registered by a module passed with --import"
        )
    return factory


def names(kind: str) -> list[str]:
    """Registered names of ``kind``, sorted.

    Args:
        kind: One of ``KINDS``.

    Raises:
        RegistryError: If ``kind`` is unknown.
    """
    _check_kind(kind)
    return sorted(_PARTS[kind])


def requirements(kind: str, name: str) -> dict[str, Any]:
    """What the part registered as ``name`` needs of the config (``register``'s ``requires``);
    empty for an unknown name (the builder reports that one).

    Args:
        kind: One of ``KINDS``.
        name: The registered name.

    Raises:
        RegistryError: If ``kind`` is unknown.
    """
    _check_kind(kind)
    return dict(_REQUIRES[kind].get(name, {}))


def origin(obj: Any) -> str:
    """``module.qualname`` of a class or function (of an instance: of its class).

    Args:
        obj: A class, a function or an instance.
    """
    target = obj if isinstance(obj, type) or inspect.isroutine(obj) else type(obj)
    return f"{target.__module__}.{target.__qualname__}"


def build(kind: str, name: str, args: dict[str, Any], **context: Any) -> Any:
    """Call the factory of ``name`` with ``context`` and ``args``; a bad argument becomes an
    error naming the part (TypeError from a wrong keyword, ValueError from a bad value).

    Args:
        kind: One of ``KINDS``.
        name: The registered name.
        args: The config's arguments for the factory.
        **context: What dqnlib passes for the kind (e.g. ``seed``, ``observation_space``).

    Returns:
        What the factory returns.

    Raises:
        RegistryError: If the name is unknown, ``args`` sets a context key, or the factory raises
            TypeError or ValueError.
    """
    factory = lookup(kind, name)
    clash = set(args) & set(context)
    if clash:
        raise RegistryError(f"{kind} {name!r}: args may not set {sorted(clash)} (given by dqnlib)")
    try:
        return factory(**context, **args)
    except (TypeError, ValueError) as err:
        raise RegistryError(f"{kind} {name!r} with args {args}: {err}") from None
