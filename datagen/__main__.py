"""``python -m datagen ...`` (and ``accelerate launch -m datagen build ...``)."""
import sys

from datagen.cli import main

if __name__ == "__main__":
    sys.exit(main())
