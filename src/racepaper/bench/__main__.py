"""``python -m racepaper.bench``: see :mod:`racepaper.bench`."""

import sys

from . import main

sys.exit(main())
