"""Figure 1 of the paper, on its own (the sheet and each subfigure): `python paper_figures/fig1.py [--out DIR]`."""

import sys

from codesign.cli import main

if __name__ == "__main__":
    out = sys.argv[sys.argv.index("--out") + 1] if "--out" in sys.argv else "paper_figures/output/fig1"
    sys.exit(main(["reproduce", "--figures", "fig1", "--out", out]))
