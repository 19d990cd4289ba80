"""Numba's ``njit`` and ``prange`` for the package's kernels, with the kernel cache's stamped
locators installed first (:mod:`ipsdem.engine.kernel_cache`).

Every module that defines a kernel takes its decorator from here, so that the locators are
in place before the first kernel is defined, and numba is imported only by the code that
compiles or runs kernels: ``import ipsdem``, ``read_results`` and ``ipsdem --help`` do not
pay numba's import.
"""

from ipsdem.engine import kernel_cache

kernel_cache.install()

from numba import njit, prange  # noqa: E402

__all__ = ["njit", "prange"]
