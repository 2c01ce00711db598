"""Unknown keys in our TOML files are errors, not silence.

A misspelt table or key (``[ordring]``) would otherwise be ignored and its default used without
a word. `check_keys` walks a parsed file against a schema of the keys it may hold and raises an
`InputError` naming the file, the line, the key and its close matches.

A schema is a dict of allowed keys, each mapped to the schema of its value: ``None`` for a
value of any shape, a dict for a table, ``[schema]`` for an array (of tables). The key `ANY`
stands for any name (tables keyed by user ids, such as ``[solver.ID]``).
"""

from __future__ import annotations

import difflib
import re

from lipsync_core.errors import InputError

ANY = "*"

_HEADER = re.compile(r"^\[(\[?)\s*([^\[\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r'^("[^"]*"|[A-Za-z0-9_\-]+(?:\s*\.\s*[A-Za-z0-9_\-]+)*)\s*=')


def _parts(dotted: str) -> tuple[str, ...]:
    return tuple(p.strip().strip('"') for p in dotted.split("."))


def line_of(text: str, path: tuple) -> int | None:
    """The 1-based line where ``path`` (keys, and indices into arrays of tables) is set, or
    where its table starts; None when it cannot be found."""
    want = tuple(path)
    current: tuple = ()
    counts: dict[tuple, int] = {}
    for i, raw in enumerate(text.splitlines()):
        s = raw.strip()
        m = _HEADER.match(s)
        if m:
            names = _parts(m.group(2))
            if m.group(1):  # [[array]]: the n-th table of that array
                counts[names] = counts.get(names, -1) + 1
                current = (*names, counts[names])
            else:
                current = names
            if current[: len(want)] == want:
                return i + 1
            continue
        m = _KEY.match(s)
        if m:
            full = current + _parts(m.group(1))
            if full[: len(want)] == want or want[: len(full)] == full:
                return i + 1
    return None


def _dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def check_keys(data, schema, source: str, text: str = "", path: tuple = ()) -> None:
    """Raise `InputError` at the first key of ``data`` that ``schema`` does not allow."""
    if schema is None:
        return
    if isinstance(schema, list):
        if isinstance(data, list):
            for i, item in enumerate(data):
                check_keys(item, schema[0], source, text, (*path, i))
        return
    if not isinstance(data, dict):
        return
    for key, value in data.items():
        if key in schema:
            sub = schema[key]
        elif ANY in schema and (isinstance(value, dict) or not isinstance(schema[ANY], dict)):
            sub = schema[ANY]  # a named table (a plain value under a misspelt key is no table)
        else:
            known = sorted(k for k in schema if k != ANY)
            close = difflib.get_close_matches(key, known, n=3, cutoff=0.6)
            hint = f"did you mean {' or '.join(close)}?" if close else f"expected one of {', '.join(known)}"
            where = _dotted((*path, key))
            line = line_of(text, (*path, key)) if text else None
            table = f"[{_dotted(path)}]" if path else "the top level"
            raise InputError(f"unknown key {key!r} in {table} ({hint})", source,
                             f"line {line} {where}" if line else where)
        check_keys(value, sub, source, text, (*path, key))


def close_matches(word: str, options) -> str:
    """' (did you mean X?)' for the nearest of ``options``, or ''."""
    close = difflib.get_close_matches(str(word), list(options), n=2, cutoff=0.6)
    return f" (did you mean {' or '.join(close)}?)" if close else ""
