"""lipsync_core: constraint-based lip-sync animation (Krejsa & Liarokapis), baselines, formats, metrics.

Pure library: arrays and dataclasses in and out, no printing, no network. The `lipsync` CLI
(`lipsync_core.cli`) is the thin edge that reads and writes files.
"""

from lipsync_core.errors import InputError

__version__ = "0.1.0"

__all__ = ["InputError", "__version__"]
