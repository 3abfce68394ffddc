"""For the tutorial notebooks: show the PNGs (and SVGs) a run writes.

In Jupyter (an IPython kernel) :func:`show` displays each image; in a plain Python, such as
``tests/test_notebooks.py`` running a notebook's cells as a script, IPython is not needed and
it prints each path instead. Either way a missing or empty file is an error.
"""

from __future__ import annotations

from pathlib import Path


def _kernel():
    try:
        from IPython import get_ipython
    except ImportError:
        return None
    return get_ipython()


def show(*paths, width: int | None = None) -> list[Path]:
    """Display the images at ``paths`` (``width`` in pixels: the file's own if None); returns
    the paths. Raises FileNotFoundError for a missing or empty file."""
    out = []
    for p in paths:
        path = Path(p)
        if not path.is_file() or path.stat().st_size == 0:
            raise FileNotFoundError(f"no image at {path}")
        out.append(path)
    if _kernel() is not None:
        from IPython.display import SVG, Image, display

        for path in out:
            display(SVG(filename=str(path)) if path.suffix.lower() == ".svg"
                    else Image(filename=str(path), width=width))
    else:
        for path in out:
            print(f"image: {path}")
    return out
