"""``python -m sb3_vlog.commands``: the ``sb3-vlog`` command."""

import sys

from sb3_vlog.commands import main

sys.exit(main())
