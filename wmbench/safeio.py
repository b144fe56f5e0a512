"""Reading files that may be hostile: regular files only, bounded size, bounded nesting.

Every file wmbench reads because a user (or a file a user was given) names it goes
through here: config TOML (conditions, scenarios, models, studies), waypoint CSVs,
``sql --file``, and the store's own manifests and journal. A FIFO, a device
(``/dev/zero``) or a folder is refused before a byte is read (opened non-blocking, so a
FIFO without a writer never hangs); a file is read only up to its cap (``/proc`` files
report size 0, so the cap holds while reading, not only on ``st_size``); a parsed JSON or
TOML value nested deeper than a limit is one error line, never a RecursionError.
"""

from __future__ import annotations

import json
import os
import stat
import sys
from typing import Any

from wmbench.errors import WmbenchError

MAX_INPUT_BYTES = 16 << 20  # a config file, a SQL file, a waypoint CSV
MAX_DEPTH = 64  # nesting of a parsed JSON/TOML value (wmbench's own are below 10)
_CHUNK = 1 << 20


def human(n: int) -> str:
    """'16 MiB', '5.7 KiB', '12 bytes'."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            v = n / size
            return f"{v:.0f} {unit}" if v >= 10 or v == int(v) else f"{v:.1f} {unit}"
    return f"{n} bytes"


def _kind_of(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def open_regular(path: str | os.PathLike, what: str, *, follow: bool = True) -> int:
    """A file descriptor of ``path`` opened for reading, only if it is a regular file.

    Opened with O_NONBLOCK (a FIFO with no writer would block a plain open) and, unless
    ``follow``, O_NOFOLLOW (a symbolic link is refused). WmbenchError otherwise; the
    caller closes the descriptor."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise WmbenchError(f"{what} not found: {path}") from None
    except OSError as e:
        if not follow and os.path.islink(path):
            raise WmbenchError(f"{what} {path} is a symbolic link (not followed)") from None
        raise WmbenchError(f"cannot read {what} {path}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise WmbenchError(f"{what} {path} is {_kind_of(st.st_mode)}, not a regular file")
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_fd(fd: int, limit: int, what: str, path: Any) -> bytes:
    """Everything in ``fd``, at most ``limit`` bytes (WmbenchError beyond)."""
    size = os.fstat(fd).st_size
    if size > limit:
        raise WmbenchError(f"{what} {path} is {human(size)}, larger than the limit of "
                           f"{human(limit)}")
    parts, total = [], 0
    while True:
        try:
            b = os.read(fd, min(_CHUNK, limit + 1 - total))
        except BlockingIOError:  # a regular file never blocks; be safe anyway
            break
        if not b:
            break
        parts.append(b)
        total += len(b)
        if total > limit:
            raise WmbenchError(f"{what} {path} is larger than the limit of {human(limit)}")
    return b"".join(parts)


def read_bytes(path: str | os.PathLike, what: str, limit: int = MAX_INPUT_BYTES, *,
               follow: bool = True) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`open_regular`)."""
    fd = open_regular(path, what, follow=follow)
    try:
        return read_fd(fd, limit, what, path)
    except OSError as e:
        raise WmbenchError(f"cannot read {what} {path}: {e.strerror or e}") from None
    finally:
        os.close(fd)


def read_text(path: str | os.PathLike, what: str, limit: int = MAX_INPUT_BYTES) -> str:
    """:func:`read_bytes` decoded as UTF-8 (one error line when it is not)."""
    data = read_bytes(path, what, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise WmbenchError(f"{what} {path} is not UTF-8 text (byte {e.start})") from None


def read_stdin(what: str, limit: int = MAX_INPUT_BYTES) -> str:
    """Standard input as text, at most ``limit`` characters."""
    text = sys.stdin.read(limit + 1)
    if len(text) > limit:
        raise WmbenchError(f"{what} on standard input is larger than the limit of "
                           f"{human(limit)}")
    return text


def depth(obj: Any, limit: int = MAX_DEPTH) -> int:
    """Nesting depth of lists/tuples/dicts in ``obj`` (iterative, level by level; stops
    past ``limit``)."""
    containers = (dict, list, tuple)
    level = [obj] if isinstance(obj, containers) else []
    d = 0
    while level and d <= limit:
        d += 1
        nxt = []
        for v in level:
            nxt.extend(x for x in (v.values() if isinstance(v, dict) else v)
                       if isinstance(x, containers))
        level = nxt
    return d


def loads_json(data: bytes | str, what: str, max_depth: int = MAX_DEPTH) -> Any:
    """``json.loads`` that refuses values nested deeper than ``max_depth`` (ValueError)."""
    try:
        obj = json.loads(data)
    except RecursionError:
        raise ValueError(f"{what} is nested too deeply") from None
    raw = data.encode() if isinstance(data, str) else data
    # fewer brackets than levels allowed: it cannot be nested too deeply (skip the walk)
    if raw.count(b"[") + raw.count(b"{") > max_depth and depth(obj, max_depth) > max_depth:
        raise ValueError(f"{what} is nested deeper than {max_depth} levels")
    return obj


def loads_toml(text: str, source: Any, max_depth: int = MAX_DEPTH) -> dict[str, Any]:
    """``tomllib.loads`` with one WmbenchError for malformed or too deeply nested input."""
    import tomllib

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise WmbenchError(f"malformed TOML in {source}: {e}") from None
    except RecursionError:
        raise WmbenchError(f"malformed TOML in {source}: nested too deeply") from None
    if depth(raw, max_depth) > max_depth:
        raise WmbenchError(f"malformed TOML in {source}: nested deeper than {max_depth} "
                           "levels")
    return raw
