"""The clip's curves over its tags as a PNG."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.clip import Clip
from lipsync_core.fileio import write_atomic
from stimuli.exporters.base import Exporter


def _write(clip: Clip, path: Path, ctx: dict) -> None:
    from lipsync_core.plot import figure_png, plot_curves  # off start-up: 578 ms (matplotlib)

    write_atomic(path, figure_png(plot_curves([clip], ctx["tags"], ctx["visemes"]), **(
        {"dpi": ctx["dpi"]} if "dpi" in ctx else {})))


EXPORTERS = (Exporter("plot", (".curves.png", ".png"), _write, "the clip's curves over its tags",
                      needs=("tags", "visemes")),)
