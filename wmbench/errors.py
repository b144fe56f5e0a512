"""The one exception type the CLI turns into a single stderr line and exit code 2, and
the did-you-mean of an unknown name."""

from __future__ import annotations

from collections.abc import Iterable


class WmbenchError(Exception):
    """A known, user-facing error (bad input, missing or corrupted artifact)."""


def close_matches(name: str, known: Iterable[str], n: int = 3) -> list[str]:
    """The known names closest to ``name`` (difflib's ratio, at least 0.6; a known name
    that starts with ``name`` or differs only in case counts too), best first."""
    import difflib

    names = list(dict.fromkeys(known))
    found = difflib.get_close_matches(name, names, n=n, cutoff=0.6)
    low = name.lower()
    extra = [k for k in names if k not in found and (k.lower() == low or (
        len(name) >= 3 and k.lower().startswith(low)))]
    return (found + extra)[:n]


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """' (did you mean 'ekf'?)' or ' (did you mean 'a', 'b' or 'c'?)'; '' without one."""
    found = close_matches(name, known)
    if not found:
        return ""
    quoted = [repr(f) for f in found]
    text = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return f" (did you mean {text}?)"
