"""``python -m apprentice`` runs the CLI."""

from apprentice.cli import main

main()
