"""``python -m bench`` is the ``calbench`` command."""

import sys

from .cli import main

sys.exit(main())
