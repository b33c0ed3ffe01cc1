import sys

from slerp.cli import main

sys.exit(main())
