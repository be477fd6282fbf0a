"""``python -m auvpf.cli COMMAND ...`` (the same as the ``auvpf`` script)."""

import sys

from auvpf.cli import main

sys.exit(main())
