"""The paper's allan study alone: ``gimbal-sim reproduce --only allan``.

Run: ``python experiments/reproduce_allan.py --out DIR [--quick] [--seed N]``.
The study lives in ``gimbal_sim.reproduce`` (so the installed wheel has it).
"""

import sys

from gimbal_sim.commands.reproduce import study_main

if __name__ == "__main__":
    sys.exit(study_main("allan"))
