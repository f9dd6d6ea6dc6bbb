"""Optional third-party modules: import them or say which extra installs them.

``cvxpy`` and ``clarabel`` (the reference SOCP of TOPP, the SOS certificates, the
conic contact paths) are in the ``convex`` extra of pyproject.toml, not in the
base dependencies. `require` turns their ``ImportError`` into a `MissingDependencyError`
that names the feature and the command that installs the extra.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from singletrack.errors import MissingDependencyError

__all__ = ["EXTRAS", "require"]

#: module -> the pyproject extra that installs it
EXTRAS = {"cvxpy": "convex", "clarabel": "convex", "scs": "convex"}


def require(module: str, feature: str) -> ModuleType:
    """Import ``module`` for ``feature``; if it is missing, raise `MissingDependencyError` naming the extra.

    Examples
    --------
    >>> require("math", "a doctest").pi > 3
    True
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra = EXTRAS.get(module)
        how = f"pip install 'singletrack[{extra}]'" if extra else f"pip install {module}"
        raise MissingDependencyError(
            f"{feature} needs {module!r}, which is not installed ({exc}); install it with: {how}") from None
