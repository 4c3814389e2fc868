"""Numba kernels compiled on demand: serially for small arrays, in parallel for large ones.

A ``parallel=True`` kernel takes 3-5x longer to compile than the same loop compiled
serially (numba's parfor passes; measured on a 2-core machine: 38.6 s against 11.8 s for
the 17 kernels of a first Wiener restoration), and on a small frame its threads buy
nothing. :func:`kernel` compiles each kernel from one source twice, each on first use:
serially for calls whose largest array has fewer than :data:`PARALLEL_FROM` elements (the
README's demo frame, a user's first run), in parallel above. ``prange`` is ``range`` when
compiled serially, so both versions compute the same thing, reductions included; the
tests check both against plain-numpy references. Both are cached by numba (the serial
version under the kernel's name with ``_serial`` appended).
"""

from __future__ import annotations

import functools
import types
from collections.abc import Callable

import numba
import numpy as np

__all__ = ["PARALLEL_FROM", "Kernel", "kernel"]

#: Calls whose largest array has at least this many elements run the parallel version.
PARALLEL_FROM = 1 << 18


def _renamed(fn: Callable, suffix: str) -> Callable:
    """A copy of ``fn`` whose qualified name ends in ``suffix`` (numba names its cache
    files by the qualified name: the two versions must not share them)."""
    g = types.FunctionType(
        fn.__code__, fn.__globals__, fn.__name__ + suffix, fn.__defaults__, fn.__closure__
    )
    g.__qualname__ = fn.__qualname__ + suffix
    g.__module__ = fn.__module__
    g.__doc__ = fn.__doc__
    return g


class Kernel:
    """A numba kernel with a serial and a parallel version, picked by the size of the call's
    largest array (see the module doc).

    Parameters
    ----------
    fn : callable
        The kernel's Python source (loops over ``numba.prange``).
    cache : bool
        Cache both versions on disk (numba's ``cache``; a function without a source file,
        such as one typed into a prompt, cannot be cached).
    **options
        Passed to ``numba.njit`` for both versions (e.g. ``fastmath=True``).

    Examples
    --------
    >>> import numpy as np
    >>> @kernel(cache=False)
    ... def total(x):
    ...     s = 0.0
    ...     for i in numba.prange(x.size):
    ...         s += x[i]
    ...     return s
    >>> total(np.ones(10)), total.pick((np.ones(10),)) is total.serial
    (10.0, True)
    """

    def __init__(self, fn: Callable, cache: bool = True, **options) -> None:
        functools.update_wrapper(self, fn)
        self.parallel = numba.njit(parallel=True, cache=cache, **options)(fn)
        self.serial = numba.njit(cache=cache, **options)(_renamed(fn, "_serial"))

    def pick(self, args: tuple) -> Callable:
        """The version that a call with ``args`` runs."""
        n = max((a.size for a in args if isinstance(a, np.ndarray)), default=0)
        return self.parallel if n >= PARALLEL_FROM else self.serial

    def __call__(self, *args):
        return self.pick(args)(*args)


def kernel(**options) -> Callable[[Callable], Kernel]:
    """Decorator: a :class:`Kernel` (``options`` as for ``numba.njit``, e.g.
    ``fastmath=True``; ``parallel`` is set by the kernel, ``cache`` defaults to True).

    Parameters
    ----------
    **options
        Passed to :class:`Kernel`.

    Returns
    -------
    callable
        The decorator.

    Examples
    --------
    >>> import numpy as np
    >>> @kernel(fastmath=True, cache=False)
    ... def scale(x, a):
    ...     for i in numba.prange(x.size):
    ...         x[i] *= a
    >>> x = np.ones(4); scale(x, 2.0); x.tolist()
    [2.0, 2.0, 2.0, 2.0]
    """

    def wrap(fn: Callable) -> Kernel:
        return Kernel(fn, **options)

    return wrap
