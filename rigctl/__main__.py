"""``python -m rigctl``: the same command line as the ``rigctl`` script."""

from .cli import main

raise SystemExit(main())
