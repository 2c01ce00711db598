"""A stimulus set's character: one of our heads (``character = "human"`` or ``"cartoon"``; a
spec without one keeps the cartoon every set had before), or the user's avatar
(``character = "x.glb"``, optionally ``retarget = "table.toml"``). Checked when the spec is read,
so a set never stops half-built over it, and described in the manifest (our head's kind and
source; an avatar's hash, convention, retarget and where its face is, for the study client to
place it)."""

from __future__ import annotations

from pathlib import Path

from lipsync_core.errors import InputError
from stimuli.heads import KINDS, check_kind

#: Avatar files a set takes as they are (a .gltf with side files would need packing first).
SUFFIXES = (".glb", ".vrm")


def is_avatar(spec: dict) -> bool:
    """Whether the spec's character is the user's avatar (not one of our heads)."""
    return "character" in spec and spec["character"] not in KINDS


def head_entry(head) -> dict:
    """The manifest's ``character`` for one of our heads: its kind and where it comes from."""
    return {"kind": "head", "head": head.name, **({"source": dict(head.asset)} if head.asset else {})}


def check_character(spec: dict, base: Path, src: str) -> None:
    """Raise InputError (naming the spec and its key) unless the spec's character and retarget,
    if given, are one of our heads, or an avatar the set can play and render and a table that
    drives it."""
    from stimuli.avatars.face import choose_retarget  # off start-up: 154 ms
    from stimuli.avatars.reading import avatar_meshes, check_decodable, read_avatar

    for key in ("retarget", "convention"):
        if key in spec and "character" not in spec:
            raise InputError(f"{key} needs character = \"avatar.glb\" (the avatar it drives)", src, key)
    if "retarget" in spec and "character" not in spec:
        raise InputError("retarget needs character = \"avatar.glb\" (the avatar it drives)", src, "retarget")
    if "character" not in spec:
        return
    rel = spec["character"]
    if rel in KINDS:
        for key in ("retarget", "convention"):
            if key in spec:
                raise InputError(f"{key} drives a user's avatar, not our {rel} head", src, key)
        check_kind(rel, src, "character")
        return
    if not isinstance(rel, str) or not rel.lower().endswith(SUFFIXES):
        raise InputError(f"expected one of our heads ({', '.join(KINDS)}) or the path of a .glb or .vrm "
                         f"avatar, got {rel!r} (a .gltf: `npx @gltf-transform/cli copy in.gltf out.glb` "
                         "packs it)", src, "character")
    path = base / rel
    if not path.is_file():
        raise InputError(f"avatar file not found: {rel}", src, "character")
    try:
        gltf = read_avatar(path)
        check_decodable(gltf, path)  # the set's video must render it, and the client show it
        meshes = avatar_meshes(gltf)
        if "retarget" in spec and "convention" in spec:
            raise InputError("give retarget or convention, not both", src, "convention")
        if "retarget" in spec:
            table = spec["retarget"]
            if not isinstance(table, str) or not (base / table).is_file():
                raise InputError(f"retarget table not found: {table!r}", src, "retarget")
            from stimuli.avatars.retarget import load_table  # off start-up: 222 ms

            load_table(base / table)
        else:
            choice = spec.get("convention")
            if choice is not None and not isinstance(choice, str):
                raise InputError("convention must be a face set's name (arkit, oculus, ...)", src,
                                 "convention")
            choose_retarget(gltf, meshes, choice)
    except InputError as e:
        raise InputError(f"character {rel}: {e}", src, "character") from None


def retarget_of(spec: dict, base: Path):
    """The spec's retarget table, or its ``convention``'s name, or None (the avatar's best)."""
    from stimuli.avatars.retarget import load_table  # off start-up: 218 ms

    return load_table(base / spec["retarget"]) if "retarget" in spec else spec.get("convention")


def manifest_entry(spec: dict, base: Path, copied: Path, face) -> dict:
    """The manifest's ``character``: source file and hash, convention, retarget, placement."""
    from stimuli.avatars.render import placement  # off start-up: 219 ms
    from stimuli.avatars.weights import FPS
    from stimuli.pipeline import sha256_file

    table = spec.get("retarget")
    return {
        "kind": "avatar", "file": copied.name, "source": spec["character"],
        "source_sha256": sha256_file(base / spec["character"]), "convention": face.kind,
        "retarget": ({"source": table, "sha256": sha256_file(base / table)} if table
                     else {"source": face.retarget.source}),
        "weights_fps": FPS, "placement": placement(face),
    }
