"""Run the Khronos glTF-Validator (npm gltf-validator, via node) on a file."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def validate_gltf(path: str | Path) -> dict:
    """The validator's report (``issues.numErrors``, ``numWarnings``, ``messages``)."""
    node = shutil.which("node")
    if node is None:
        raise RuntimeError("node is not installed (the glTF-Validator runs on Node.js)")
    # The validator runs in the kit's folder: a path relative to the caller's must be resolved first.
    r = subprocess.run([node, str(ROOT / "stimuli" / "validate_gltf.mjs"), str(Path(path).resolve())],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    if r.returncode != 0:
        raise RuntimeError(f"glTF-Validator failed: {r.stderr.strip()[:400]}")
    return json.loads(r.stdout)
