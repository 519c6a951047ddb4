"""``python -m gimbal_rs``: the same command line as the ``gimbal-rs`` console script."""

import sys

from .cli import main

sys.exit(main())
