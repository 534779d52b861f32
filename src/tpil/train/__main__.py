"""``torchrun --nproc-per-node N -m tpil.train --data ... --out ...``: ``tpil train`` under torchrun."""

import sys

from tpil.cli import main

sys.exit(main(["train", *sys.argv[1:]]))
