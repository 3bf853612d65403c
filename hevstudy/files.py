"""Reading input files with bounded work: regular files only, of bounded size."""

from __future__ import annotations

import stat as _stat
from pathlib import Path

from hevstudy.errors import ConfigError


def read_regular_file(path: str | Path, *, max_bytes: int, what: str) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; ConfigError otherwise.

    A device (/dev/zero, /dev/urandom), a FIFO or a socket is refused before it is opened, and
    at most ``max_bytes + 1`` bytes are read, so no input can make the read hang or grow
    without bound.
    """
    p = Path(path)
    file = str(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError("file not found", file=file, hint="check the path") from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=file[:300]) from None
    except ValueError:  # a NUL byte in the path
        raise ConfigError("invalid file name", file=file[:300]) from None
    if _stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"is a directory, expected {what}", file=file)
    if not _stat.S_ISREG(st.st_mode):
        raise ConfigError(
            f"not a regular file (a device, pipe or socket), expected {what}", file=file
        )
    if st.st_size > max_bytes:
        raise ConfigError(
            f"file is {st.st_size} bytes; {what} may have at most {max_bytes}", file=file
        )
    try:
        with p.open("rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=file) from None
    if len(raw) > max_bytes:
        raise ConfigError(
            f"file has more than {max_bytes} bytes; {what} may have at most that", file=file
        )
    return raw
