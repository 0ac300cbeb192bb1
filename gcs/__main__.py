"""``python -m gcs``: the ground station CLI (``tiltgcs``)."""

import sys

from gcs.cli import main

if __name__ == "__main__":
    sys.exit(main())
