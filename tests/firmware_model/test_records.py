"""fast_init (issue 31): a frozen slotted dataclass keeps its behaviour with the faster ``__init__``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import pytest

from firmware_model.records import fast_init


@dataclass(frozen=True, slots=True)
class _Plain:
    a: float
    b: int = 2
    c: tuple[int, ...] = ()
    d: str = dataclasses.field(default="x", kw_only=True)


@fast_init
@dataclass(frozen=True, slots=True)
class _Fast:
    a: float
    b: int = 2
    c: tuple[int, ...] = ()
    d: str = dataclasses.field(default="x", kw_only=True)


def _view(r: object) -> tuple[object, ...]:
    return tuple(getattr(r, f.name) for f in dataclasses.fields(r))  # type: ignore[arg-type]


@pytest.mark.parametrize(("args", "kwargs"), [((1.5,), {}), ((1.5, 3), {}), ((1.5,), {"c": (1,), "d": "y"}),
                                              ((), {"a": 0.5, "b": 7})])
def test_fast_init_fills_the_fields_as_the_generated_init_does(args, kwargs):
    assert _view(_Fast(*args, **kwargs)) == _view(_Plain(*args, **kwargs))


def test_fast_init_keeps_the_record_frozen_equal_hashable_and_replaceable():
    r = _Fast(1.0, 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.a = 2.0  # type: ignore[misc]
    assert r == _Fast(1.0, 3) and hash(r) == hash(_Fast(1.0, 3)) and r != _Fast(1.0, 4)
    assert dataclasses.replace(r, b=5) == _Fast(1.0, 5)
    assert repr(r) == "_Fast(a=1.0, b=3, c=(), d='x')"


def test_fast_init_keeps_keyword_only_fields_keyword_only_and_required_fields_required():
    with pytest.raises(TypeError):
        _Fast(1.0, 2, (), "y")  # type: ignore[misc]
    with pytest.raises(TypeError):
        _Fast()  # type: ignore[call-arg]


def test_fast_init_refuses_what_it_cannot_reproduce():
    @dataclass(frozen=True)
    class NoSlots:
        a: int

    @dataclass(frozen=True, slots=True)
    class PostInit:
        a: int

        def __post_init__(self) -> None:
            pass

    @dataclass(frozen=True, slots=True)
    class Factory:
        a: list[int] = field(default_factory=list)

    for cls in (NoSlots, PostInit, Factory):
        with pytest.raises(TypeError):
            fast_init(cls)
