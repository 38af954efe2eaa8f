"""``python -m upp.weights``: list the shipped policies and their headline figures."""

from upp.weights import main

raise SystemExit(main())
