"""``python -m cgt_drjit.cli``: the same as ``cgt-render``."""

import sys

from . import main

sys.exit(main())
