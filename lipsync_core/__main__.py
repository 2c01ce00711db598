"""``python -m lipsync_core ARGS`` is ``lipsync ARGS`` (a worker's fresh process, an uninstalled tree)."""

import sys

from lipsync_core.entry import main

if __name__ == "__main__":
    sys.exit(main())
