"""The paper's disturbance study alone: ``gimbal-sim reproduce --only disturbance``.

Run: ``python experiments/reproduce_disturbance.py --out DIR [--quick] [--seed N]``.
The study lives in ``gimbal_sim.reproduce`` (so the installed wheel has it).
"""

import sys

from gimbal_sim.commands.reproduce import study_main

if __name__ == "__main__":
    sys.exit(study_main("disturbance"))
