"""Numba kernels compiled on demand, in parallel for large arrays; numpy or a serial
compilation for small ones.

A ``parallel=True`` kernel takes 3-5x longer to compile than the same loop compiled
serially (numba's parfor passes; measured on a 2-core machine: 38.6 s against 11.8 s for
the 17 kernels of a first Wiener restoration), and on a small frame its threads buy
nothing; even the serial compilation (~0.2-1.4 s a kernel) is most of a first run on a
small frame. The kernels exist for large frames: one pass, no temporaries, all cores.
:func:`kernel` therefore gives each kernel a version for small calls, those whose largest
array has fewer than :data:`PARALLEL_FROM` elements (the README's demo frame, a user's
first run):

* ``small=`` a numpy function written from the same formula, where the kernel is an
  elementwise pass or a reduction that numpy says in a line or two (the Wiener filter,
  its conjugate-gradient steps, the frame checks): nothing to compile, and on such
  sizes as fast;
* otherwise the kernel's own source compiled serially (``prange`` is ``range`` then, so
  both compilations compute the same thing, reductions included), cached by numba under
  the kernel's name with ``_serial`` appended.

The tests check every version against plain-numpy references written from the formula
(``tests/test_kernels.py``).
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
    small : callable, optional
        The version for small calls, a numpy function with the kernel's signature and
        effect (same outputs written, same value returned); default: ``fn`` compiled
        serially.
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
    >>> total(np.ones(10)), total.pick((np.ones(10),)) is total.small
    (10.0, True)
    """

    def __init__(
        self, fn: Callable, small: Callable | None = None, cache: bool = True, **options
    ) -> None:
        functools.update_wrapper(self, fn)
        self.parallel = numba.njit(parallel=True, cache=cache, **options)(fn)
        #: the serial compilation (None where a numpy version serves small calls)
        self.serial = (
            None
            if small is not None
            else numba.njit(cache=cache, **options)(_renamed(fn, "_serial"))
        )
        #: the version for calls below :data:`PARALLEL_FROM` elements
        self.small = small if small is not None else self.serial

    def pick(self, args: tuple) -> Callable:
        """The version that a call with ``args`` runs."""
        n = max((a.size for a in args if isinstance(a, np.ndarray)), default=0)
        return self.parallel if n >= PARALLEL_FROM else self.small

    def __call__(self, *args):
        return self.pick(args)(*args)


def kernel(**options) -> Callable[[Callable], Kernel]:
    """Decorator: a :class:`Kernel` (``small``: its numpy version for small calls;
    ``options`` as for ``numba.njit``, e.g. ``fastmath=True``; ``parallel`` is set by the
    kernel, ``cache`` defaults to True).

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
