"""``python -m locojax``: the same command line as ``locojax``."""

from .cli import main

main()
