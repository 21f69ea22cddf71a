"""Figures: one function per figure kind, matplotlib with the Agg backend, no display."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from codesign.plant import DisturbanceWindow  # noqa: E402
from codesign.runner import ControllerRun  # noqa: E402

__all__ = ["plot_panels", "shade_windows", "LABELS", "STYLE"]

LABELS = {"imsmc": "co-design IMSMC", "robust": "robust SMC", "adaptive": "adaptive SMC", "mfac": "data-driven SMC"}
STYLE = {
    "imsmc": {"color": "C3", "lw": 1.6},
    "robust": {"color": "C0", "lw": 1.2, "ls": "--"},
    "adaptive": {"color": "C2", "lw": 1.2, "ls": "-."},
    "mfac": {"color": "C1", "lw": 1.2, "ls": ":"},
}


def shade_windows(ax: plt.Axes, windows: Sequence[DisturbanceWindow]) -> None:
    for i, w in enumerate(windows):
        ax.axvspan(w.start, w.stop, color="0.85", zorder=0, label="disturbance f(k)" if i == 0 else None)


def _series(run: ControllerRun, panel: str, output: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    tr = run.trajectory
    kind, idx = panel[0], int(panel[1:]) - 1
    if kind == "x":
        return np.arange(tr.x.shape[0]), tr.x[:, idx]
    if kind == "y":
        assert output is not None
        return np.arange(tr.x.shape[0]), tr.x @ output[idx]
    data = tr.u if kind == "u" else tr.s
    return np.arange(data.shape[0]), data[:, idx]


_YLABEL = {"x": "$x_{%s}(k)$", "u": "$u_{%s}(k)$", "s": "$s_{%s}(k)$", "y": "$y_{%s}(k)$"}
_TITLE = {"x": "State", "u": "Control input", "s": "Sliding variable", "y": "System output"}


def plot_panels(
    runs: Mapping[str, ControllerRun],
    panels: Sequence[str],
    windows: Sequence[DisturbanceWindow],
    path: Path | Sequence[Path],
    title: str = "",
    output: np.ndarray | None = None,
    ncols: int = 3,
) -> None:
    """One panel per series (``x1``, ``u1``, ``s1``, ``y1`` …), every controller in each; the
    disturbance windows shaded. Saved to each path given (png and/or pdf)."""
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.0 * ncols, 2.8 * nrows), squeeze=False)
    for ax, panel in zip(axes.flat, panels, strict=False):
        shade_windows(ax, windows)
        for name, run in runs.items():
            k, v = _series(run, panel, output)
            ax.plot(k, v, label=LABELS.get(name, name), **STYLE.get(name, {}))
        sub = panel[1:] if (output is not None and output.shape[0] > 1) or panel[0] == "x" else ""
        ax.set_ylabel(_YLABEL[panel[0]] % sub if sub else _YLABEL[panel[0]].replace("_{%s}", ""))
        ax.set_xlabel("$k$")
        ax.set_title(f"{_TITLE[panel[0]]} {ax.get_ylabel()}", fontsize=10)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False, bbox_to_anchor=(0.5, 0.0))
    if title:
        fig.suptitle(title, parse_math=False)  # a description is text, not mathtext
    fig.tight_layout(rect=(0, 0.06, 1, 0.97 if title else 1))
    for p in [path] if isinstance(path, str | Path) else path:
        fig.savefig(p, dpi=150, metadata={"CreationDate": None} if str(p).endswith(".pdf") else {"Software": None})
    plt.close(fig)
