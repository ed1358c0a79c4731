"""``python -m bench`` is the ``calbench`` command."""

import sys

from bench.cli.main import main

sys.exit(main())
