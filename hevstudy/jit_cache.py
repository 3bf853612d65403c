"""Where numba keeps the DP kernels it compiles (``cache=True``): a per-user cache folder.

numba's default puts the cache beside the source, in the package's ``__pycache__``: an
editable install (or a checkout on ``PYTHONPATH``) then gets compiled files written into the
package folder (issue 22). Imported by ``dp/kernels.py`` (and the experimental ``convex/ipm_banded.py``) before its first kernel is defined
(``dp/kernels_nd.py`` imports that module before its own).

The folder is, in order:

* ``NUMBA_CACHE_DIR`` when the user set it (left to numba, which falls back to its default
  where that folder is not writable);
* ``$XDG_CACHE_HOME/hevstudy/numba``, else ``~/.cache/hevstudy/numba``, when it can be
  created and written;
* else ``<temp dir>/hevstudy-numba-<user>``, when it can;
* else numba's own choice (beside the source, else its user-wide folder).

In a folder this module chose, the package's own kernels are filed by what they were compiled
from, not by where the checkout lies (``PackageLocator``): under ``hevstudy-<hash>/<subpackage>``,
the hash taken over every module of the package that compiles numba functions and over the numpy and llvmlite
versions (``package_kernel_hash``). A fresh clone of the same code (CI clones the repository
for every run) or a second virtual environment then loads the kernels an earlier one compiled
instead of compiling them again (``hevstudy run configs/dpm_parallel_hev_jn1015.yaml`` in a
second copy of the package at another path: 3.4 s against the first copy's 26.2 s, measured
2026-12-25), and the folder no longer grows by a subfolder per clone; a change to one of those
modules starts a new subfolder, and then all but the eight most recently written others are
removed (``prune_kernel_folders``). Since
any such change gives a new hash, kernels that call kernels of another module are never
loaded against an older callee (the kernels, in ``dp/kernels.py`` and ``dp/kernels_nd.py``,
import nothing else of the package). Other code's numba functions, and every function when
the user set ``NUMBA_CACHE_DIR``, keep numba's own locators (numba keys those by the source
file's folder and checks the source's content hash).
"""

from __future__ import annotations

import functools
import getpass
import hashlib
import importlib.metadata
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

#: the folder ``configure`` chose, None when numba keeps its own
CACHE_DIR: str | None = None


def _writable(folder: Path) -> bool:
    """True when ``folder`` exists or can be made, and a file can be written in it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError:
        return False
    return True


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no name for the uid (a container)
        return str(os.getuid()) if hasattr(os, "getuid") else "user"


def candidates() -> list[Path]:
    """The folders tried, in order (module docstring)."""
    out = []
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    try:
        base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
        out.append(base / "hevstudy" / "numba")
    except RuntimeError:  # no home folder to be found
        pass
    out.append(Path(tempfile.gettempdir()) / f"hevstudy-numba-{_user()}")
    return out


#: set beside ``NUMBA_CACHE_DIR`` when this module chose the folder, so that a worker process,
#: which inherits both, knows the folder is this module's and not the user's
_MARK = "HEVSTUDY_NUMBA_CACHE_DIR"


def configure() -> str | None:
    """Point numba's cache at the first writable folder of ``candidates`` unless the user set
    ``NUMBA_CACHE_DIR``; returns the folder (None: numba's default). Sets the environment
    variable too, so that worker processes use the same folder."""
    global CACHE_DIR
    mine = os.environ.get("NUMBA_CACHE_DIR")
    if mine and mine != os.environ.get(_MARK):
        return None  # the user's folder, the user's numba
    for folder in [Path(mine)] if mine else candidates():
        if _writable(folder):
            CACHE_DIR = str(folder)
            os.environ["NUMBA_CACHE_DIR"] = os.environ[_MARK] = CACHE_DIR
            if "numba" in sys.modules:
                # numba read its environment when it was imported: its locator reads
                # ``config.CACHE_DIR`` when a cached function is defined, after this
                from numba.core import config

                config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]
            _install_locator()
            return CACHE_DIR
    return None


#: the package folder, whose numba modules ``PackageLocator`` files by content
PACKAGE_DIR = Path(__file__).resolve().parent
#: what a module that compiles numba functions holds: a decorator or a call of one
_COMPILES = re.compile(rb"\b(?:njit|jit|vectorize|guvectorize|cfunc|stencil)\b")


@functools.lru_cache(maxsize=4)
def package_kernel_hash(folder: Path = PACKAGE_DIR) -> str:
    """SHA-256 (16 hex digits) over the relative path and bytes of every module of the package
    in ``folder`` that compiles numba functions (``_COMPILES``: the kernels, and so everything
    they can call or inline; a module that only sets numba's threads is not one) and
    over the numpy and llvmlite versions, which numba's own index does not check (it checks
    numba's version, the Python version, the CPU and the source): two environments with the
    same code and other numpy must not load each other's kernels (found in review)."""
    h = hashlib.sha256()
    for dist in ("numpy", "llvmlite"):
        try:
            version = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            version = "-"
        h.update(f"{dist}={version}\0".encode())
    for path in sorted(folder.rglob("*.py")):
        data = path.read_bytes()
        if path.name != "jit_cache.py" and _COMPILES.search(data):  # this file compiles none
            h.update(path.relative_to(folder).as_posix().encode() + b"\0")
            h.update(data + b"\0")
    return h.hexdigest()[:16]


def _install_locator() -> None:
    """Put ``PackageLocator`` first among numba's cache locators (in this process; every
    process that defines the kernels imports this module first)."""
    try:
        from numba.core import caching
    except ImportError:  # numba missing: the kernels' own import fails with its message
        return
    impl = getattr(caching, "CacheImpl", None)
    classes = getattr(impl, "_locator_classes", None)
    if not isinstance(classes, list):  # another numba: its own locators
        return
    locator = _locator_class(caching)
    if not any(getattr(c, "__name__", "") == locator.__name__ for c in classes):
        classes.insert(0, locator)


#: kernel folders (``hevstudy-<hash>``) kept beside a new one: each edit of a kernel module, and
#: each numpy or llvmlite version, makes a folder of 15-30 MB (measured), which would otherwise
#: pile up where numba's path-named folders were overwritten in place (found in review)
KEEP_KERNEL_FOLDERS = 8


def prune_kernel_folders(
    cache_dir: Path, current: str, keep: int = KEEP_KERNEL_FOLDERS
) -> list[Path]:
    """Remove the ``hevstudy-*`` folders of ``cache_dir`` but ``current`` and the ``keep`` most
    recently written others; returns the removed ones. A folder another process still reads
    costs that process a compile, never a wrong kernel (numba compiles when a file is gone)."""
    others = []
    for path in cache_dir.glob("hevstudy-*"):
        if path.name == current or not path.is_dir():
            continue
        try:
            others.append((path.stat().st_mtime, path))
        except OSError:
            continue
    others.sort(reverse=True)
    removed = []
    for _, path in others[keep:]:
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


@functools.lru_cache(maxsize=1)
def _prune_once(cache_dir: str, current: str) -> None:
    """``prune_kernel_folders`` once a process, when ``current`` is a new folder."""
    if not (Path(cache_dir) / current).exists():
        prune_kernel_folders(Path(cache_dir), current)


@functools.lru_cache(maxsize=1)
def _locator_class(caching: Any) -> type:
    base = caching.UserProvidedCacheLocator

    class PackageLocator(base):  # type: ignore[misc, valid-type]
        """numba's user-folder locator for this package's modules, filed under
        ``<CACHE_DIR>/hevstudy-<package_kernel_hash>/<subpackage>`` instead of a folder named
        by the checkout's path; the source stamp stays numba's (the file's content hash)."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            super().__init__(py_func, py_file)
            rel = Path(py_file).resolve().parent.relative_to(PACKAGE_DIR)
            self._cache_path = os.path.join(
                str(CACHE_DIR), f"hevstudy-{package_kernel_hash()}", *rel.parts
            )

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if CACHE_DIR is None:
                return None
            try:
                Path(py_file).resolve().relative_to(PACKAGE_DIR)
            except (ValueError, OSError):
                return None  # not this package's: numba's next locator
            _prune_once(str(CACHE_DIR), f"hevstudy-{package_kernel_hash()}")
            return super().from_function(py_func, py_file)

    return PackageLocator


configure()
