"""Writing a matplotlib figure to PNG, atomically, without pyplot (no GUI backend)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

__all__ = ['save_png']


def save_png(fig: Any, path: str | os.PathLike[str], dpi: float = 100.0) -> Path:
    """Write ``fig`` to ``path`` as PNG through a temporary file; return the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    tmp = out.with_name(out.name + '.tmp')
    fig.savefig(tmp, format='png', dpi=dpi)
    os.replace(tmp, out)
    return out
