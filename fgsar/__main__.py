"""``python -m fgsar``: the command line (same as the ``fgsar`` script)."""

from fgsar.cli import main_exit

main_exit()
