"""Writing a results file, text or figure, with its folder made first."""

from __future__ import annotations

import sys
from pathlib import Path


def write_report(path: Path, text: str) -> Path:
    """Write `text` to `path` and say so on stderr."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(f"wrote {path}", file=sys.stderr)
    return path


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure as the results' figures are saved (110 dpi, tight box) and close it."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
