"""``python -m train slotnet ...`` (and ``accelerate launch -m train slotnet ...``)."""
import sys

from train.cli import main

sys.exit(main())
