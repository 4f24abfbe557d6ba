"""``python -m softkoop`` runs the command-line interface."""

from softkoop.cli import main

raise SystemExit(main())
