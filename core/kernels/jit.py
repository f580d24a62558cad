"""The one way the project compiles a kernel: ``@kernel`` is numba's ``njit`` with the
project's options -- cached on disk (``cache=True``: beside the module, in its
``__pycache__``, or where that is not writable in numba's user cache), and without the GIL
(``nogil``). No fast-math: each operation is the IEEE one its reference does, in the same
order (``core.reference``)."""
from __future__ import annotations

from numba import njit


#: numba's options for every kernel
OPTIONS = dict(cache=True, nogil=True)


def kernel(f):
    """``f`` compiled at its first call (never at import) with :data:`OPTIONS`."""
    return njit(**OPTIONS)(f)
