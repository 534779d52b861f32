"""``torchrun --nproc-per-node N -m tpil.train --data ... --out ...``: ``tpil train`` under torchrun."""

import sys

from tpil.train.command import main

sys.exit(main(sys.argv[1:]))
