"""Curves of one or more clips per parameter, with the tags and their constraints marked."""

from __future__ import annotations

import io
from collections.abc import Sequence

from matplotlib.figure import Figure

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.curves import sample_times
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet, default_visemes

_COLORS = {"constraint": "#1f77b4", "baseline": "#d62728", "dominance": "#2ca02c"}


def plot_curves(clips: Sequence[Clip], tags: TagTrack | None = None,
                visemes: VisemeSet | None = None, fps: float = 500.0,
                labels: Sequence[str] | None = None) -> Figure:
    """A figure with one row per rig parameter: every clip's curve overlaid (and its keys), the
    tag onsets as vertical lines labelled with their visemes, and each tag's admissible interval
    for that parameter as a grey bar (absolute: a diamond; relative: a triangle)."""
    visemes = visemes or default_visemes()
    labels = list(labels) if labels else [c.method for c in clips]
    duration = max([c.duration for c in clips] + ([tags.duration] if tags else []))
    times = sample_times(duration, fps)
    height = 1.45 * len(rig.PARAMETERS) + 1.2
    # fixed margins, not constrained layout: a batch draws one of these per line, and the
    # layout engine was a third of the cost
    fig = Figure(figsize=(12, height))
    fig.subplots_adjust(left=0.11, right=0.985, top=1 - 0.55 / height, bottom=0.5 / height, hspace=0.12)
    axes = fig.subplots(len(rig.PARAMETERS), 1, sharex=True)
    onsets = [t.time for t in tags.tags] if tags else []
    for ax, name in zip(axes, rig.PARAMETERS, strict=True):
        lo, hi = rig.value_range(name)
        if tags:
            # one artist per kind of mark (not one per tag): the same picture at a fraction of the cost
            ax.vlines(onsets, lo - 0.05, hi + 0.05, color="0.85", lw=0.8, zorder=0)
            marks = {"absolute": ([], []), "up": ([], []), "down": ([], []), "bar": ([], [], [])}
            for tag in tags.tags:
                c = visemes[tag.viseme].constraints.get(name)
                if c is None:
                    continue
                if c.kind == "absolute":
                    marks["absolute"][0].append(tag.time)
                    marks["absolute"][1].append(c.lo)
                elif c.kind == "relative":
                    side = marks["up" if c.lo > 0 else "down"]
                    side[0].append(tag.time)
                    side[1].append(hi * 0.9)
                else:
                    bar = marks["bar"]
                    bar[0].append(tag.time)
                    bar[1].append(max(c.lo, lo))
                    bar[2].append(min(c.hi, hi))
            if marks["absolute"][0]:
                ax.plot(*marks["absolute"], "D", color="0.35", ms=4, zorder=3)
            for key, marker in (("up", "^"), ("down", "v")):
                if marks[key][0]:
                    ax.plot(*marks[key], marker, color="0.35", ms=4, ls="none")
            if marks["bar"][0]:
                ax.vlines(*marks["bar"], color="0.55", lw=5, alpha=0.5, zorder=1)
        for clip, label in zip(clips, labels, strict=True):
            color = _COLORS.get(clip.method)
            curve = clip.curves[name]
            ax.plot(times, curve(times), color=color, lw=1.6, label=label, zorder=2)
            if len(curve) <= 400:
                ax.plot(curve.t, curve.v, ".", color=color, ms=3, zorder=2)
        ax.axhline(0, color="0.6", lw=0.5)
        ax.set_ylim(lo - 0.05, hi + 0.05)
        ax.set_ylabel(name.replace("_", " "), rotation=0, ha="right", va="center", fontsize=9)
        ax.tick_params(labelsize=8)
    if tags:
        top = axes[0].secondary_xaxis("top")
        top.set_xticks([t.time for t in tags.tags], [t.viseme for t in tags.tags], fontsize=8)
    axes[0].legend(loc="upper right", fontsize=8, ncol=len(clips))
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(0, duration if duration > 0 else 1.0)
    return fig


def figure_png(fig: Figure, dpi: int = 110) -> bytes:
    """The figure as PNG bytes (callers write them atomically)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


__all__ = ["figure_png", "plot_curves"]
