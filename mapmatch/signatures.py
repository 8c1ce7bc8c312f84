"""What a plugin's callable accepts: the core adapts to matchers that lack an option."""

from __future__ import annotations

import inspect
from typing import Any

__all__ = ["accepts"]


def accepts(fn: Any, *names: str) -> bool:
    """True when ``fn`` takes every keyword in ``names`` (or any keyword, by ``**kwargs``).

    Examples
    --------
    >>> accepts(lambda image, *, rng=None: None, "rng")
    True
    >>> accepts(lambda image: None, "rng")
    False
    """
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return True
    return all(n in params for n in names)
