"""``python -m slotnet ...``: the ``slotnet`` command (init, predict, export, evaluate)."""
import sys

from slotnet.cli import main

if __name__ == "__main__":
    sys.exit(main())
