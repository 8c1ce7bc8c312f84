"""Optional dependencies, imported only when a feature that needs one runs.

``import mapmatch`` never imports rosbags, pymavlink, dask or pyarrow; a feature whose
extra is missing raises one line naming the extra to install.
"""

from __future__ import annotations

import importlib
from typing import Any

from ..errors import MapmatchError

__all__ = ["MissingExtraError", "require_extra"]


class MissingExtraError(MapmatchError, ImportError):
    """An optional dependency of the feature asked for is not installed."""


def require_extra(module: str, extra: str, what: str) -> Any:
    """Import ``module``, or raise a one-line error naming the extra that installs it.

    Raises
    ------
    MissingExtraError
        ``"<what> needs <package>: pip install 'mapmatch[<extra>]'"``.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{what} needs {module.split('.')[0]}: pip install 'mapmatch[{extra}]'") from None
