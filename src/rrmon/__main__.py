"""``python -m rrmon`` runs the command line."""

from rrmon.cli import main

main()
