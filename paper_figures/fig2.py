"""Figure 2 of the paper, on its own (the sheet and each subfigure): `python paper_figures/fig2.py [--out DIR]`."""

import sys

from codesign.cli import main

if __name__ == "__main__":
    out = sys.argv[sys.argv.index("--out") + 1] if "--out" in sys.argv else "paper_figures/output/fig2"
    sys.exit(main(["reproduce", "--figures", "fig2", "--out", out]))
