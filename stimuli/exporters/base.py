"""What an exporter is: a named format, its file suffixes, what it needs beyond the clip, and
what of a clip it cannot carry (said once on stderr, or refused with ``--strict``)."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError


@dataclass(frozen=True)
class Exporter:
    """A format of the exporters' table. ``write(clip, path, context)`` writes the file; the
    context holds what the format needs beyond the clip (``needs``: ``tags``, ``character``,
    ``wav``...), and a writer may leave what it reports in it (a retargeted glb's summary)."""

    name: str
    suffixes: tuple[str, ...]
    write: Callable[[Clip, Path, dict], None]
    what: str
    needs: tuple[str, ...] = ()
    loses: str | None = None          # what of a clip this format cannot show
    options: dict[str, str] = field(default_factory=dict)  # context key -> its meaning

    @property
    def suffix(self) -> str:
        """The file suffix it writes by default."""
        return self.suffixes[0]


@lru_cache(maxsize=4)
def viseme_table(filename: str) -> dict:
    """A TOML table of ours in `stimuli/` mapping our visemes to another tool's names."""
    return tomllib.loads(resources.files("stimuli").joinpath(filename).read_text())


def name_for(viseme: str, names: dict[str, str], index: int, filename: str) -> str:
    """Tag ``index``'s name in another tool's set; a viseme the table lacks is an error naming
    the tag and the table."""
    name = names.get(viseme)
    if name is None:
        raise InputError(f"viseme {viseme!r} has no name in {filename}", "tags", f"tags[{index}]")
    return name
