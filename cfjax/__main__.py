"""``python -m cfjax``: the ``cfjax`` command."""

import sys

from cfjax.faces.cli import main

sys.exit(main())
