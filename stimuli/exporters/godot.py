"""Godot's Animation resource (text ``.tres``): one track per morph target of our head, exact to
the clip's curves. Godot 3 (``godot3-tres``): a bezier track on the MeshInstance's
``blend_shapes/NAME`` property, each key's handles a third of its interval along our Hermite
tangents, so the engine's cubic is the clip's own (the layout: Godot 3.2's ``Animation``
resource as its text format saves it; read back by Godot 3.2.3 itself in the tests).

The weights are our head's morph weights (`stimuli.export.weight_keys`: signed parameters split,
the seal's press and the tuck's lift included), at the keys the glb uses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lipsync_core.clip import Clip
from lipsync_core.fileio import write_atomic
from stimuli.character import TARGETS
from stimuli.exporters.base import Exporter

#: Where our head's mesh sits under the node an AnimationPlayer animates from, when Godot
#: imports our glb (``head`` holding ``face``).
DEFAULT_NODE = "head/face"


def _numbers(values) -> str:
    return ", ".join(f"{float(v):.7g}" for v in values)


def godot3_animation(clip: Clip, node: str = DEFAULT_NODE, name: str | None = None) -> str:
    """The clip as a Godot 3 text Animation resource: a bezier track per target that moves."""
    from stimuli.export import weight_keys  # off start-up: 25 ms

    times, keys = weight_keys(clip)
    length = max(clip.duration, float(times[-1]))
    lines = ['[gd_resource type="Animation" format=2]', "", "[resource]",
             f'resource_name = "{name or clip.method}"', f"length = {length:.7g}"]
    h_prev = np.diff(times, prepend=times[0])
    h_next = np.diff(times, append=times[-1])
    track = 0
    for j, target in enumerate(TARGETS):
        if not np.any(keys[:, 1, j]) and not np.any(keys[:, 0, j]) and not np.any(keys[:, 2, j]):
            continue
        points = np.stack([keys[:, 1, j], -h_prev / 3, -keys[:, 0, j] * h_prev / 3,
                           h_next / 3, keys[:, 2, j] * h_next / 3], axis=1).reshape(-1)
        lines += [f'tracks/{track}/type = "bezier"',
                  f'tracks/{track}/path = NodePath("{node}:blend_shapes/{target}")',
                  f"tracks/{track}/interp = 1", f"tracks/{track}/loop_wrap = true",
                  f"tracks/{track}/imported = false", f"tracks/{track}/enabled = true",
                  f"tracks/{track}/keys = {{", f'"points": PoolRealArray( {_numbers(points)} ),',
                  f'"times": PoolRealArray( {_numbers(times)} )', "}"]
        track += 1
    return "\n".join(lines) + "\n"


def _write3(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, godot3_animation(clip, ctx.get("node") or DEFAULT_NODE))


EXPORTERS = (Exporter("godot3-tres", (".godot3.tres",), _write3,
                      "Godot 3 Animation resource: a bezier track per blend shape of our head, exact",
                      options={"node": f"the MeshInstance's path from the AnimationPlayer's root "
                                       f"(default {DEFAULT_NODE}, our glb as Godot imports it)"},
                      loses="the head and eye turns (only the morph targets are tracks)"),)
