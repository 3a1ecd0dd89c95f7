"""``python -m gearlib.cli``: the same as the ``gearlib`` command."""
import sys

from . import main

sys.exit(main())
