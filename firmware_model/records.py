"""Frozen records built every cycle, at the cost of a plain class: :func:`fast_init`.

A frozen dataclass's generated ``__init__`` sets each field through
``object.__setattr__`` (its own ``__setattr__`` refuses), a call with a
global and an attribute lookup per field: the status record's 30 fields cost
about three times what filling 30 slots costs. :func:`fast_init` gives a
frozen, slotted dataclass an ``__init__`` with the same signature (the
fields in order, their defaults, keyword-only fields keyword-only) that
writes each slot through the slot's own descriptor instead. Nothing else
changes: the class is still a dataclass (``fields``, ``replace``,
``asdict``), still frozen (assigning a field raises
``FrozenInstanceError``), with the same equality, hash and repr.

Only for records without ``__post_init__``, ``InitVar`` or default
factories (what the loop builds each cycle); anything else is refused when
the class is defined.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = ["fast_init"]


def fast_init(cls: type[T]) -> type[T]:
    """Replace the ``__init__`` of frozen slotted dataclass ``cls`` (see the module docstring).

    Raises
    ------
    TypeError
        ``cls`` is not a frozen slotted dataclass, or has ``__post_init__``,
        an ``InitVar``, a field left out of ``__init__`` or a default factory.
    """
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__}: fast_init is for frozen dataclasses with slots")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: fast_init cannot run __post_init__")
    fields = dataclasses.fields(cls)  # type: ignore[arg-type]
    generated = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    if generated != [f.name for f in fields]:
        raise TypeError(f"{cls.__name__}: fast_init needs __init__ to take the fields alone (no InitVar)")
    names: dict[str, Any] = {}
    positional: list[str] = []
    keyword: list[str] = []
    body: list[str] = []
    for i, f in enumerate(fields):
        if not f.init or f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: fast_init needs every field in __init__, without a factory")
        param = f.name
        if f.default is not dataclasses.MISSING:
            names[f"_default_{i}"] = f.default
            param += f"=_default_{i}"
        (keyword if f.kw_only else positional).append(param)
        names[f"_set_{i}"] = getattr(cls, f.name).__set__  # the slot's member descriptor
        body.append(f"    _set_{i}(self, {f.name})")
    signature = ", ".join(["self", *positional, *(["*", *keyword] if keyword else [])])
    source = f"def __init__({signature}):\n" + "\n".join(body or ["    pass"]) + "\n"
    exec(source, names)  # noqa: S102 - the source is built above from the field names alone
    init = names["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init  # type: ignore[method-assign]
    return cls
