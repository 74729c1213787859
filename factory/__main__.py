"""``python -m factory`` = the ``graspfactory`` command."""

import sys

from factory.cli import main

sys.exit(main())
