"""The oracle registry: ``make_oracle(name, robot, **options)`` and ``register_oracle``.

Built-in names: ``"li"`` (:class:`LinearOracle`), ``"lqr"`` (:class:`LQROracle`), ``"prev"``
(:class:`PreviewOracle`), ``"mpc"`` (:class:`MPCOracle`). A user's oracle is any subclass of
:class:`~ogmp.oracles.base.Oracle` implementing ``_solve(plan) -> Reference``; register it once and
every tool that takes an oracle name takes it too::

    from ogmp.oracles import Oracle, register_oracle

    @register_oracle("mine")
    class MyOracle(Oracle):
        def _solve(self, plan):
            ...

    oracle = make_oracle("mine", robot)

``make_oracle`` also accepts ``"package.module:ClassName"`` or ``"path/to/file.py:ClassName"`` for
classes not registered.
"""

from __future__ import annotations

import importlib
import importlib.util
import pathlib
import sys
from collections.abc import Callable
from types import ModuleType
from typing import Any

from ogmp.models.robot import RobotModel
from ogmp.oracles.base import Oracle

__all__ = ["available_oracles", "make_oracle", "oracle_class", "register_oracle"]

_REGISTRY: dict[str, type[Oracle]] = {}


def register_oracle(
    name: str, cls: type[Oracle] | None = None
) -> Callable[[type[Oracle]], type[Oracle]] | type[Oracle]:
    """Register ``cls`` under ``name``; usable as ``register_oracle("x", Cls)`` or as a decorator."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"name: must be a non-empty string without ':', got {name!r}")

    def _register(klass: type[Oracle]) -> type[Oracle]:
        if not (isinstance(klass, type) and issubclass(klass, Oracle)):
            raise ValueError(f"cls: {klass!r} is not a subclass of ogmp.oracles.Oracle")
        existing = _REGISTRY.get(name)
        if existing is not None and existing is not klass:
            raise ValueError(f"name: {name!r} is already registered to {existing.__qualname__}")
        _REGISTRY[name] = klass
        return klass

    return _register(cls) if cls is not None else _register


def available_oracles() -> list[str]:
    """Registered oracle names."""
    return sorted(_REGISTRY)


def _import(module_name: str) -> ModuleType:
    """A module by dotted name, or a Python file by path (``path/to/my_oracle.py``)."""
    if module_name.endswith(".py"):
        path = pathlib.Path(module_name)
        if not path.is_file():
            raise ImportError(f"no file {module_name!r}")
        spec = importlib.util.spec_from_file_location(f"ogmp_user_oracle_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        sys.modules[spec.name] = module  # type: ignore[union-attr]
        spec.loader.exec_module(module)  # type: ignore[union-attr]
        return module
    return importlib.import_module(module_name)


def _resolve(name: str) -> type[Oracle]:
    if name in _REGISTRY:
        return _REGISTRY[name]
    if isinstance(name, str) and ":" in name:
        module_name, _, attr = name.rpartition(":")
        try:
            klass = getattr(_import(module_name), attr)
        except (ImportError, AttributeError, OSError) as exc:
            raise ValueError(f"oracle: cannot import {name!r}: {exc}") from exc
        if not (isinstance(klass, type) and issubclass(klass, Oracle)):
            raise ValueError(f"oracle: {name!r} is not a subclass of ogmp.oracles.Oracle")
        return klass
    raise ValueError(f"oracle: unknown oracle {name!r}; registered: {available_oracles()} (or 'module:Class')")


def oracle_class(name: str) -> type[Oracle]:
    """The class ``make_oracle(name)`` would build; ``ValueError`` naming ``name`` if there is none."""
    if not isinstance(name, str):
        raise ValueError(f"oracle: expected a registered name or 'module:Class', got {name!r}")
    return _resolve(name)


def make_oracle(name: str, robot: RobotModel | None = None, **options: Any) -> Oracle:
    """Build the oracle registered as ``name`` for ``robot`` (default: the packaged biped)."""
    return _resolve(name)(robot, **options)
