"""Numba's on-disk cache of ipsdem's kernels, stamped with all the sources they inline.

Numba keys a cached kernel on the file that defines it (in numba 0.68, a hash of its text),
but a kernel inlines kernels of other files: the time-step loop of
:mod:`ipsdem.engine.timestep` inlines the contact laws of :mod:`ipsdem.engine.contact`
through :mod:`ipsdem.engine.forces`.  After a change to one of those (an edit, or an upgrade
that leaves ``engine/timestep.py`` as it was: pip leaves the cache files in
``__pycache__``), numba would load the loop's old machine code and run the old law: an edit
of ``engine/contact/pressure_solution.py`` alone would not reach the pair loop.

:func:`install` puts locators in front of numba's own that stamp each ipsdem kernel's
cache entry with numba's stamp and a digest of all the package's kernel sources
(:func:`kernel_sources`), so that a change to any of them makes numba compile the kernels
anew, once, and cache them again.  Functions outside the package are left to numba's
own locators.  :mod:`ipsdem.engine.jit`, where every kernel takes its decorator, installs
them before any kernel is defined.
(A list of locators set by ``NUMBA_CACHE_LOCATOR_CLASSES`` replaces numba's, and then
these stamps do not apply.)
"""

from __future__ import annotations

import functools
import hashlib
import threading
import time
import warnings
from pathlib import Path

from numba.core import caching

#: the package's folder (this module is in its ``engine/``): every kernel source is under it
PACKAGE = Path(__file__).resolve().parents[1]
#: the packed layouts, relative to the package: no kernel, but the kernels fold in its names
PARAMS = Path("engine", "params.py")

#: numba's locators that the stamped ones derive from, in numba's order of preference
_BASES = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")


def _kernel_texts(root: Path) -> list[tuple[Path, bytes]]:
    """The kernel sources of :func:`kernel_sources` with their contents, each read once."""
    out = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if path == root / PARAMS or b"njit" in text or b"intrinsic" in text:
            out.append((path, text))
    return out


def kernel_sources(root: Path = PACKAGE) -> list[Path]:
    """The files of the package at ``root``, in any of its folders, that compiled kernels
    are made of: those that define one (their text names ``njit`` or ``intrinsic``) and
    ``engine/params.py``, whose integer names the kernels fold in as constants.  In path
    order."""
    return [path for path, _ in _kernel_texts(root)]


def source_digest(root: Path = PACKAGE) -> str:
    """SHA-256 of the kernel sources' relative paths and contents (:func:`kernel_sources`)."""
    h = hashlib.sha256()
    for path, text in _kernel_texts(root):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(text + b"\0")
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _package_digest() -> str:
    return source_digest(PACKAGE)


def _in_package(py_file: str) -> bool:
    try:
        Path(py_file).resolve().relative_to(PACKAGE)
    except (OSError, ValueError):
        return False
    return True


class _PackageStamped:
    """Mixin for a numba locator: only for the package's files, and stamped with the digest
    of all its kernel sources as well as the defining file's."""

    def get_source_stamp(self):
        return (super().get_source_stamp(), _package_digest())

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _in_package(py_file):
            return None
        return super().from_function(py_func, py_file)


def _numba_class(name: str):
    # numba 0.59-0.60 name them with a leading underscore
    return getattr(caching, name, None) or getattr(caching, "_" + name, None)


def install() -> bool:
    """Put the stamped locators first in numba's list (once); False, with a warning, where
    this numba's cache is not laid out as expected (its own locators then apply)."""
    impl = _numba_class("CacheImpl")
    classes = getattr(impl, "_locator_classes", None)
    bases = [_numba_class(name) for name in _BASES]
    if not isinstance(classes, list) or any(b is None for b in bases):
        warnings.warn("ipsdem: this numba's cache locators are not as expected; a cached "
                      "kernel is then not recompiled after a change to the kernels it "
                      "inlines (clear __pycache__ after an upgrade)", RuntimeWarning,
                      stacklevel=2)
        return False
    if not any(issubclass(c, _PackageStamped) for c in classes):
        stamped = [type("PackageStamped" + b.__name__.lstrip("_"), (_PackageStamped, b), {})
                   for b in bases]
        classes[:0] = stamped
    return True


def cached(dispatcher) -> bool | None:
    """Whether calling the kernel ``dispatcher`` needs no compilation: it has machine code
    in this process already, or numba's cache on disk holds an entry for it with the
    current stamps (:func:`install`) for this machine.  None where this numba's cache is
    not laid out as expected (it cannot be told).

    An entry for other argument types would count too; a run calls each kernel with the
    same ones (the roles of :class:`ipsdem.engine.state.State` own the arrays), so its
    entries are a run's."""
    if dispatcher.overloads:
        return True
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()  # {} when missing or stamped otherwise
        magic = dispatcher.targetctx.codegen().magic_tuple()
        code = hashlib.sha256(dispatcher.py_func.__code__.co_code).hexdigest()
        return any(key[1] == magic and key[2][0] == code for key in index)
    except (AttributeError, OSError, TypeError, IndexError, ValueError):
        return None


class CompileClock:
    """Wall time this thread spends in numba's compiler, compiling kernels or loading them
    from the cache (numba holds its compiler lock for both), while entered; ``compiled``
    says whether any was compiled rather than loaded.  Re-entering adds to the total."""

    def __init__(self):
        from numba.core import event

        self._event = event
        self._thread = threading.get_ident()
        self.seconds = 0.0
        self.compiled = False
        self._depth = 0
        self._since = 0.0
        clock = self

        class _Lock(event.Listener):
            def on_start(self, ev):
                if threading.get_ident() == clock._thread:
                    if clock._depth == 0:
                        clock._since = time.perf_counter()
                    clock._depth += 1

            def on_end(self, ev):
                if threading.get_ident() == clock._thread and clock._depth > 0:
                    clock._depth -= 1
                    if clock._depth == 0:
                        clock.seconds += time.perf_counter() - clock._since

        class _Compile(event.Listener):
            def on_start(self, ev):
                if threading.get_ident() == clock._thread:
                    clock.compiled = True

            def on_end(self, ev):
                pass

        self._listeners = (("numba:compiler_lock", _Lock()), ("numba:compile", _Compile()))

    def __enter__(self):
        self._thread = threading.get_ident()
        for kind, listener in self._listeners:
            self._event.register(kind, listener)
        return self

    def __exit__(self, *exc):
        for kind, listener in self._listeners:
            self._event.unregister(kind, listener)
        return False
