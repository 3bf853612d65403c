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

numba keys its cache files by the source file's folder (one subfolder per checkout) and
checks each against the source's content hash, so several checkouts or versions share the
folder without mixing their kernels.
"""

from __future__ import annotations

import getpass
import os
import sys
import tempfile
from pathlib import Path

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


def configure() -> str | None:
    """Point numba's cache at the first writable folder of ``candidates`` unless the user set
    ``NUMBA_CACHE_DIR``; returns the folder (None: numba's default). Sets the environment
    variable too, so that worker processes use the same folder."""
    global CACHE_DIR
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    for folder in candidates():
        if _writable(folder):
            CACHE_DIR = str(folder)
            os.environ["NUMBA_CACHE_DIR"] = CACHE_DIR
            if "numba" in sys.modules:
                # numba read its environment when it was imported: its locator reads
                # ``config.CACHE_DIR`` when a cached function is defined, after this
                from numba.core import config

                config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]
            return CACHE_DIR
    return None


configure()
