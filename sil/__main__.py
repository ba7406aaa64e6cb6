"""``python -m sil``: same as the ``sil`` command."""

from sil.cli import entry

entry()
