"""``python -m benchmarks [options]``: the same as ``gimbal-sim bench [options]``."""

import sys

from benchmarks.run import main

sys.exit(main(sys.argv[1:]))
