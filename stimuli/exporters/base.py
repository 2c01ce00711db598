"""What an exporter is: a named format, its file suffixes, what it needs beyond the clip, and
what of a clip it cannot carry (said once on stderr, or refused with ``--strict``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from lipsync_core.clip import Clip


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
