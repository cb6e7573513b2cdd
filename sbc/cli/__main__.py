"""``python -m sbc.cli``: the same as the ``sbc`` command."""

from sbc.cli import main

raise SystemExit(main())
