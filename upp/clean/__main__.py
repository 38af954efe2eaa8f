"""``python -m upp.clean``: the ``upp-clean`` entry point (see :mod:`upp.clean.run`)."""

from upp.cli import clean_main

clean_main()
