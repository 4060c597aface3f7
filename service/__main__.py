"""``python -m service`` is ``gridplan``."""

import sys

from .cli import main

sys.exit(main())
