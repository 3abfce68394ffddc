"""Where vbdrake's files are: the one place for these paths.

The scenarios (``diagrams/*.yaml``) and the models (``models/``: the humanoid's SDFormat, the
``package.xml`` of ``package://vbdrake_models``, the scenes' textures and floor OBJ, the
servoing targets) stay at the top of the repository. pyproject.toml installs them inside the
package, as ``vbdrake/diagrams`` and ``vbdrake/models``, so that a wheel carries them; a source
checkout (``pip install -e .``, or ``PYTHONPATH`` on the checkout) reads them where they are.
Each function below tries the installed package first (``importlib.resources``), then the
checkout.

What vbdrake makes at run time (the marker textures of :mod:`vbdrake.servo.features`) goes to
:func:`cache_dir`, never into the installed tree.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

CACHE_ENV = "VBDRAKE_CACHE"  # overrides cache_dir()
_CHECKOUT = Path(__file__).resolve().parent.parent  # the repository root, in a source checkout


def _asset_dir(name: str) -> Path:
    """``vbdrake/NAME`` of the installed package, else ``NAME/`` of the source checkout."""
    packaged = resources.files("vbdrake") / name
    if isinstance(packaged, Path) and packaged.is_dir():
        return packaged
    checkout = _CHECKOUT / name
    if (_CHECKOUT / "pyproject.toml").is_file() and checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"vbdrake's {name}/ is neither in the installed package ({packaged}) nor in a source "
        f"checkout ({checkout}); Drake reads these files by path, so vbdrake must be installed "
        "on the file system (pip install vbdrake, or pip install -e . in a checkout)")


def diagrams_dir() -> Path:
    """The folder of the scenario files (``NAME.yaml``, ``vbdrake list``)."""
    return _asset_dir("diagrams")


def models_dir() -> Path:
    """The root of ``package://vbdrake_models`` (its ``package.xml`` is there)."""
    return _asset_dir("models")


def humanoid_dir() -> Path:
    """The humanoid's SDFormat (``vbdrake_humanoid.sdf``)."""
    return models_dir() / "humanoid"


def scenes_dir() -> Path:
    """The textures (PNG) and the floor (OBJ, MTL) of the reconstruction scenes."""
    return models_dir() / "scenes"


def targets_dir() -> Path:
    """The committed textures of the servoing posters (others are made in :func:`cache_dir`)."""
    return models_dir() / "targets"


def checkout_models_dir() -> Path:
    """``models/`` of the source checkout: where the generators of committed files
    (``python -m vbdrake.control.humanoid_model``, ``python -m vbdrake.perception.scenes``) write.
    Raises outside a checkout, rather than rewrite an installed package."""
    if not (_CHECKOUT / "pyproject.toml").is_file() or not (_CHECKOUT / "models").is_dir():
        raise FileNotFoundError(
            f"no source checkout around {Path(__file__).parent}: the committed models are "
            "regenerated in a checkout of vbdrake (or pass a directory)")
    return _CHECKOUT / "models"


def cache_dir(*parts: str) -> Path:
    """The user cache of files vbdrake makes at run time, created on demand:
    ``$VBDRAKE_CACHE``, else ``$XDG_CACHE_HOME/vbdrake``, else ``~/.cache/vbdrake``;
    ``parts`` name a subfolder."""
    root = os.environ.get(CACHE_ENV)
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME", "")
        base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"  # XDG: absolute only
        root = base / "vbdrake"
    path = Path(root).expanduser().joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path
