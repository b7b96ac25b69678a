"""Callbacks that do not keep their system alive.

pydrake stores a port's calculation callback in C++, where Python's garbage collector cannot
see it. For ``DeclareVectorOutputPort`` and events drake ≥ 1.58 breaks the cycle that a
bound method makes with its system (drake#24852, toward drake#24162), but not for
``DeclareAbstractOutputPort``: a system whose abstract output calls back into ``self`` keeps
its whole diagram alive after the last reference to it is dropped
(``tests/test_memory.py``). Such a system passes ``weak(self._calc)`` instead.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Any


def weak(method: Callable[..., Any]) -> Callable[..., Any]:
    """``method``, a bound method, called through a weak reference to its object."""
    ref = weakref.WeakMethod(method)
    name = method.__qualname__  # not ``method`` itself: that would hold its object

    def call(*args: Any) -> Any:
        bound = ref()
        if bound is None:
            raise RuntimeError(f"{name} called after its system was freed")
        return bound(*args)

    return call
