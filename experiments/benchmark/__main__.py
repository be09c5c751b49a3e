"""``python -m experiments.benchmark``: the same as ``wedge-env benchmark``."""

import sys

from .main import main

sys.exit(main())
