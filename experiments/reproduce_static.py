"""The paper's static study alone: ``gimbal-sim reproduce --only static``.

Run: ``python experiments/reproduce_static.py --out DIR [--quick] [--seed N]``.
The study lives in ``gimbal_sim.reproduce`` (so the installed wheel has it).
"""

import sys

from gimbal_sim.commands.reproduce import study_main

if __name__ == "__main__":
    sys.exit(study_main("static"))
