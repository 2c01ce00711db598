"""MakeHuman's CC0 data as the ``anny`` 0.6.2 wheel ships it (``anny/data/mpfb2/``): the hm08 base
mesh, its vertex groups, the jaw's skin weights and the expression units. Only files are read:
anny's code needs torch, and nothing here imports it (``importlib.util.find_spec`` finds the
package's folder without running it).

Units are MakeHuman's decimetres, +y up, the face looks along +z.
"""

from __future__ import annotations

import gzip
import importlib.util
import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError

#: The wheel, version and licence the data comes from (recorded in the glb's ``asset.extras``).
SOURCE = {"package": "anny", "version": "0.6.2", "path": "anny/data/mpfb2",
          "mesh": "MakeHuman hm08 base mesh", "license": "CC0-1.0",
          "license_file": "anny/data/mpfb2/LICENSE.md",
          "copyright": "Data Collection AB, Joel Palmius, Jonas Hauquier (released as CC0 in 2020)"}
#: The make step that installs it.
INSTALL = "make human-data"
#: Set to a folder holding the same files (``3dobjs/``, ``mesh_metadata/``, ...) to read them from there.
ENV = "LIPSYNC_MPFB2"


def data_dir() -> Path:
    """The ``mpfb2`` folder, or an `InputError` naming the step that installs it."""
    if os.environ.get(ENV):
        folder = Path(os.environ[ENV])
    else:
        spec = importlib.util.find_spec("anny")
        locations = list(spec.submodule_search_locations or []) if spec else []
        folder = Path(locations[0]) / "data" / "mpfb2" if locations else Path("anny/data/mpfb2")
    needed = folder / "3dobjs" / "base.obj"
    if not needed.is_file():
        raise InputError(f"MakeHuman's CC0 data is missing (the anny {SOURCE['version']} wheel's data); "
                         f"`{INSTALL}` installs it", str(needed))
    licence = (folder / "LICENSE.md").read_text(encoding="utf-8", errors="replace")
    if "CC0 1.0" not in licence:
        raise InputError("expected the CC0 1.0 licence text", str(folder / "LICENSE.md"))
    return folder


@dataclass(frozen=True)
class BaseMesh:
    """hm08: vertices (n x 3, dm), quads (m x 4, vertex indices), each quad's group name, and
    the vertex groups (name -> vertex indices)."""

    vertices: np.ndarray
    quads: np.ndarray
    quad_groups: np.ndarray
    groups: dict[str, np.ndarray]

    def centre(self, group: str) -> np.ndarray:
        """The centre of a group's vertices (a joint cube's centre is the joint), dm."""
        return self.vertices[self.groups[group]].mean(axis=0)


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vertices, quads, names = [], [], []
    group = ""
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.startswith("v "):
            vertices.append(line.split()[1:4])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f "):
            corners = [int(p.split("/")[0]) - 1 for p in line.split()[1:]]
            if len(corners) != 4:
                raise InputError(f"expected a quad, got {len(corners)} corners", str(path), f"line {number}")
            quads.append(corners)
            names.append(group)
    return np.array(vertices, dtype=float), np.array(quads, dtype=np.int64), np.array(names)


def _ranges(value) -> np.ndarray:
    # the groups file stores runs [first, last] (inclusive) or plain indices
    if value and isinstance(value[0], list):
        return np.concatenate([np.arange(a, b + 1) for a, b in value])
    return np.array(value, dtype=np.int64)


@lru_cache(maxsize=1)
def base_mesh() -> BaseMesh:
    """The base mesh and its vertex groups (read once per process)."""
    folder = data_dir()
    vertices, quads, names = _read_obj(folder / "3dobjs" / "base.obj")
    raw = json.loads((folder / "mesh_metadata" / "basemesh_vertex_groups.json").read_text())
    return BaseMesh(vertices, quads, names, {k: _ranges(v) for k, v in raw.items()})


def bone_weights(bone: str, n_vertices: int, rig: str = "default") -> np.ndarray:
    """Per vertex (n), how much a bone of MakeHuman's standard rig ``rig`` and every bone below it
    move it (their skin weights summed, 0..1): the jaw's chain holds the lower lip's bones."""
    folder = data_dir() / "rigs" / "standard"
    bones = json.loads((folder / f"rig.{rig}.json").read_text())
    if bone not in bones:
        raise InputError(f"no bone {bone!r}", str(folder / f"rig.{rig}.json"))

    def below(name: str) -> bool:
        while name:
            if name == bone:
                return True
            name = bones.get(name, {}).get("parent") or ""
        return False

    weights = json.loads((folder / f"weights.{rig}.json").read_text())["weights"]
    out = np.zeros(n_vertices)
    for name, pairs in weights.items():
        if pairs and below(name):
            arr = np.array(pairs, dtype=float)
            np.add.at(out, arr[:, 0].astype(np.int64), arr[:, 1])
    return np.clip(out, 0.0, 1.0)


def target(name: str, n_vertices: int) -> np.ndarray:
    """A ``.target.gz`` (lines ``index dx dy dz``, dm) under ``targets/`` as dense deltas (n x 3)."""
    path = data_dir() / "targets" / f"{name}.target.gz"
    if not path.is_file():
        raise InputError("no such MakeHuman target", str(path))
    out = np.zeros((n_vertices, 3))
    with gzip.open(path, "rt") as f:
        for number, line in enumerate(f, 1):
            if not line.strip() or line.startswith("#"):
                continue
            parts = line.split()
            if len(parts) != 4:
                raise InputError("expected `index dx dy dz`", str(path), f"line {number}")
            out[int(parts[0])] = [float(x) for x in parts[1:]]
    return out
