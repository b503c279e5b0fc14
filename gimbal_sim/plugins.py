"""Stages named by instance, class or dotted path: the plug-in path of every stage.

Wherever a scenario or the Python API names a stage (filter, controller,
sensors, carrier or command profile), it accepts, besides the shipped names:

===================================  =============================================
given                                means
===================================  =============================================
an object with the stage's methods   used as it is (see :mod:`gimbal_sim.stages`)
a class                              built with no arguments, plus the context
                                     keywords its constructor accepts (below)
``"my_package.my_module:MyFilter"``  that class, imported (``module.Name`` works too)
a table ``{type = "pkg.mod:Cls",     that class, built with the table's other keys
k = v, ...}``                        as keyword arguments
===================================  =============================================

Context keywords: a stage's constructor may ask for what the scenario knows
by naming it: a filter or controller ``geometry`` (the
:class:`~gimbal_sim.signals.SensorGeometry` of the scenario's plant),
``gyro`` and ``accelerometer`` (the sensor specs), ``inertia`` (kg·m², per
axis), a controller also ``friction`` (Coulomb, N·m) and ``damping``
(viscous, N·m·s/rad), per axis; a sensor stage ``physics_rate`` (Hz). A constructor that does not
name them does not get them.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gimbal_sim.stages import protocol_methods
from gimbal_sim.validation import SpecError


@contextmanager
def importable_from(folder: Path | None) -> Iterator[None]:
    """Let dotted paths name modules in ``folder`` (a scenario's own folder) while open.

    A scenario TOML may name ``my_stages:MyFilter`` with ``my_stages.py``
    beside it, whatever the working directory; the classes are resolved
    while the file is read, so the folder need not stay on the path.
    """
    if folder is None:
        yield
        return
    entry = str(Path(folder).resolve())
    sys.path.insert(0, entry)
    try:
        yield
    finally:
        if entry in sys.path:
            sys.path.remove(entry)


def is_dotted_path(text: Any) -> bool:
    """True for ``"package.module:Name"`` or ``"package.module.Name"``."""
    return isinstance(text, str) and ("." in text or ":" in text)


def load_object(path: str, key: str = "type") -> Any:
    """Import ``"package.module:Name"`` (or ``"package.module.Name"``) and return ``Name``."""
    module_name, sep, attribute = path.partition(":")
    if not sep:
        module_name, _, attribute = path.rpartition(".")
    if not module_name or not attribute:
        raise SpecError(f"{key} = {path!r} is not a dotted path; allowed: 'package.module:Name'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise SpecError(
            f"{key} = {path!r}: module {module_name!r} cannot be imported: {err}"
        ) from None
    try:
        obj = module
        for part in attribute.split("."):
            obj = getattr(obj, part)
    except AttributeError:
        raise SpecError(f"{key} = {path!r}: module {module_name!r} has no {attribute!r}") from None
    return obj


@dataclass(frozen=True)
class StagePlan:
    """A user stage to build: its class (or factory) and keyword arguments.

    :meth:`build` calls ``factory(**kwargs, **context)``, passing only the
    context keywords the factory's signature names (or all, if it takes
    ``**kwargs``).
    """

    factory: Callable[..., Any]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    name: str = ""
    protocol: type | None = None
    """The stage protocol the built object must satisfy (checked by :meth:`build`)."""

    def build(self, **context: Any) -> Any:
        try:
            parameters = inspect.signature(self.factory).parameters
        except (TypeError, ValueError):
            parameters = {}
        takes_all = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
        wanted = {
            k: v
            for k, v in context.items()
            if (takes_all or k in parameters) and k not in self.kwargs
        }
        try:
            stage = self.factory(**self.kwargs, **wanted)
        except TypeError as err:
            raise SpecError(f"{self.name}: {err}") from None
        # a factory (not a class) may return anything: refuse what is no stage
        if self.protocol is not None and not isinstance(stage, self.protocol):
            raise SpecError(
                f"{self.name} built {type(stage).__name__!r}, which lacks the methods of "
                f"gimbal_sim.stages.{self.protocol.__name__}"
            )
        return stage


def plan_of(value: Any, kind: str, protocol: type) -> StagePlan | None:
    """The :class:`StagePlan` of a class, a dotted path or a table with a dotted ``type``.

    Returns None when ``value`` names no user stage (a shipped name, a shipped
    spec, a table of a shipped type), leaving it to the stage's own factory.
    An instance of ``protocol`` is wrapped so that it is used as it is.
    """
    if isinstance(value, StagePlan):
        return value
    if isinstance(value, type):
        _check_class(value, kind, protocol, value.__qualname__)
        return StagePlan(value, {}, value.__qualname__, protocol)
    if is_dotted_path(value):
        return plan_of({"type": value}, kind, protocol)
    if isinstance(value, Mapping) and is_dotted_path(value.get("type")):
        items = dict(value)
        path = items.pop("type")
        target = load_object(path, f"{kind} type")
        if isinstance(target, type):
            _check_class(target, kind, protocol, path)
        elif not callable(target):
            raise SpecError(f"{kind} type = {path!r} is neither a class nor a callable")
        return StagePlan(target, items, path, protocol)
    if not isinstance(value, str | Mapping) and isinstance(value, protocol):
        return StagePlan(lambda: value, {}, type(value).__qualname__)
    return None


def _check_class(cls: type, kind: str, protocol: type, name: str) -> None:
    missing = [m for m in protocol_methods(protocol) if not callable(getattr(cls, m, None))]
    if missing:
        raise SpecError(
            f"{kind} {name!r} lacks {', '.join(missing)}; a {kind} stage needs the methods "
            f"of gimbal_sim.stages.{protocol.__name__}"
        )
