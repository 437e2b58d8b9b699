"""``python -m meshwright`` runs the command line."""

from meshwright.cli.app import main

main()
