"""The head's and eyes' rotation channels (rig version 2, degrees) as rotations in the
character's frame: glTF's axes, +y up, the face looking along +z, the character's left at +x.

The channels' signs are the rig's (`rig.toml`): + yaw turns to the character's left, + pitch
tilts down, + roll tilts the top of the head to its left. A pose is yaw about +y, then pitch
about the turned +x, then roll about the turned +z: R = Ry(yaw) Rx(pitch) Rz(-roll), the order
three.js calls 'YXZ'. Quaternions are (x, y, z, w), glTF's order.
"""

from __future__ import annotations

import numpy as np

from lipsync_core.clip import Clip

#: Each rotating part and its (yaw, pitch, roll) channels (None: that part has no such axis).
PARTS: dict[str, tuple[str, str, str | None]] = {
    "head": ("head_yaw", "head_pitch", "head_roll"),
    "eyes": ("eye_yaw", "eye_pitch", None),
}


def _axis_quaternions(angle: np.ndarray, axis: int) -> np.ndarray:
    q = np.zeros((len(angle), 4))
    q[:, axis] = np.sin(angle / 2)
    q[:, 3] = np.cos(angle / 2)
    return q


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton products a * b of (n x 4) quaternions (x, y, z, w)."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=1)


def quaternions(yaw, pitch, roll=0.0) -> np.ndarray:
    """(n x 4) unit quaternions (x, y, z, w) of the rig's yaw, pitch and roll (degrees)."""
    yaw, pitch, roll = np.broadcast_arrays(*(np.radians(np.atleast_1d(np.asarray(a, float)))
                                             for a in (yaw, pitch, roll)))
    return multiply(multiply(_axis_quaternions(yaw, 1), _axis_quaternions(pitch, 0)),
                    _axis_quaternions(-roll, 2))


def matrices(yaw, pitch, roll=0.0) -> np.ndarray:
    """(n x 3 x 3) rotation matrices of the same rotations as `quaternions`."""
    x, y, z, w = quaternions(yaw, pitch, roll).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def clip_angles(clip: Clip, times, part: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(yaw, pitch, roll) in degrees of ``part`` ("head" or "eyes") at ``times`` (s), or None
    when the clip carries none of that part's channels (a neutral or version-1 clip)."""
    if part not in rotating_parts(clip):
        return None
    t = np.atleast_1d(np.asarray(times, float))
    return tuple(clip.curves[n](t) if n in clip.curves else np.zeros(len(t))
                 for n in PARTS[part])  # type: ignore[return-value]


def rotating_parts(clip: Clip) -> tuple[str, ...]:
    """The parts (`PARTS`) the clip turns: those with any of their channels in the clip."""
    return tuple(p for p, names in PARTS.items() if any(n in clip.curves for n in names))
