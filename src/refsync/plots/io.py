"""Saving figures atomically."""
from pathlib import Path

from ..results.io import atomic_path


def save_figure(fig, path, dpi: int = 120) -> Path:
    import matplotlib.pyplot as plt
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path
