"""Other copies of this package in the same process: the curvedrail of each further FMU in a host.

Every pythonfmu FMU in a host shares one interpreter, and each ships only the modules it imports,
so the first FMU's copy is the one imported and may lack modules a later FMU needs.
``curvedrail_fmi.join_package`` registers each later FMU's package folder in :data:`COPIES` and
extends the packages already loaded; a subpackage loaded afterwards extends its ``__path__``
with :func:`with_copies`. Copies elsewhere on ``sys.path`` are not joined.
"""
from __future__ import annotations

import os

#: Package folders (.../resources/curvedrail) of the FMUs that joined, in the order they did.
COPIES: list[str] = []


def with_copies(path: list, name: str) -> list:
    """``path`` (a package's ``__path__``) with the same package's folder in every copy that exists."""
    sub = name.split(".")[1:]
    extra = [d for root in COPIES if (d := os.path.join(root, *sub)) not in path and os.path.isdir(d)]
    return list(path) + extra
