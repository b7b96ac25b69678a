"""``python -m pps_drake``: the ``pps-drake`` command."""

import sys

from pps_drake.cli import main

sys.exit(main())
