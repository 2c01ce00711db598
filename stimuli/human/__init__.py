"""The human character: MakeHuman's CC0 base mesh (hm08, read as data from the ``anny`` wheel)
with our rig on it. A chain: `source` (the data) -> `subdivide` -> `head` (the parts and targets)."""
