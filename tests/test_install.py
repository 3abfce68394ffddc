"""vbdrake installs like any Python package (issue 20, item 0): a wheel carries the scenarios
(diagrams/) and the models (models/), and ``vbdrake`` finds them from any folder.

The wheel is built from a copy of the files it is made of (pyproject.toml, README.md,
vbdrake/, diagrams/, models/), so that the build writes no build/ or egg-info into the checkout,
with ``pip wheel --no-deps`` (pip's build isolation fetches setuptools, as for any user).

It is installed into a fresh venv without a download of its dependencies: the venv is made by
this interpreter (``python -m venv --without-pip``: the same Python version), the wheel goes in
with this interpreter's pip (``pip --python VENV_PYTHON install --no-deps --no-index``), and a
``.pth`` file in the venv's site-packages appends this environment's site-packages to the
venv's ``sys.path``, so that drake, numpy, opencv... import from there. (``venv
--system-site-packages`` would only show the base interpreter's packages, not this venv's.) A
``.pth`` line that is a path only extends ``sys.path``: the ``.pth`` files of that folder (an
editable vbdrake's finder among them) are not run, and the venv's own site-packages, holding
the wheel's vbdrake, comes first.

The commands run without PYTHONPATH, from a folder outside the checkout, with VBDRAKE_CACHE in
the test's temporary folder.
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

from vbdrake import resources

ROOT = Path(__file__).resolve().parents[1]
WHEEL_SOURCES = ("pyproject.toml", "README.md", "vbdrake", "diagrams", "models")
JUNK = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")


def _files(folder: Path) -> set[str]:
    """Files under ``folder`` (relative, POSIX), without bytecode."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in WHEEL_SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=JUNK)
        else:
            shutil.copy2(ROOT / name, src / name)
    # an absolute path: pip reads a bare word as a package name on the index
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp / "dist"), str(src.resolve())], check=True)
    (path,) = (tmp / "dist").glob("vbdrake-*.whl")
    return path


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("venv")
    root = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True)
    python = root / ("Scripts" if os.name == "nt" else "bin") / "python"
    site = Path(subprocess.check_output(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], text=True).strip())
    deps = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (site / "_vbdrake_test_dependencies.pth").write_text("".join(f"{p}\n" for p in deps))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)], check=True)
    cwd = tmp / "elsewhere"
    cwd.mkdir()
    assert ROOT not in cwd.resolve().parents
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(VBDRAKE_CACHE=str(tmp / "cache"), PYTHONNOUSERSITE="1", MPLBACKEND="Agg")
    return {"python": python, "vbdrake": python.parent / "vbdrake", "site": site, "cwd": cwd,
            "env": env, "cache": tmp / "cache"}


def _run(venv, *args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], cwd=venv["cwd"], env=venv["env"],
                          capture_output=True, text=True, **kw)


def test_the_wheel_carries_the_code_the_scenarios_and_the_models(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [f"vbdrake/{f}" for f in _files(ROOT / "vbdrake")] + \
              [f"vbdrake/diagrams/{f}" for f in _files(ROOT / "diagrams")] + \
              [f"vbdrake/models/{f}" for f in _files(ROOT / "models")]
    missing = sorted(set(missing) - names)
    assert not missing, f"not in the wheel (pyproject.toml's packages or package-data): {missing}"
    assert not [n for n in names if n.startswith(("diagrams/", "models/"))]  # no top-level folders


def test_the_installed_vbdrake_is_the_wheel_and_lists_every_scenario(venv):
    out = _run(venv, venv["python"], "-c", "import vbdrake; print(vbdrake.__file__)", check=True)
    assert Path(out.stdout.strip()).parent == venv["site"] / "vbdrake"
    out = _run(venv, venv["vbdrake"], "list", check=True)
    listed = {line.split()[0] for line in out.stdout.splitlines() if line.strip()}
    assert listed == {p.stem for p in (ROOT / "diagrams").glob("*.yaml")}


def test_the_installed_vbdrake_runs_the_humanoid_and_writes_nothing_into_itself(venv):
    package = venv["site"] / "vbdrake"
    before = _files(package)
    out = _run(venv, venv["vbdrake"], "run", "humanoid-stand", "--set", "duration=0.5",
               "--no-meshcat", "--quiet", "--out", "out")
    assert out.returncode == 0, out.stdout + out.stderr
    metrics = json.loads((venv["cwd"] / "out" / "metrics.json").read_text())
    assert metrics["scenario"] == "humanoid-stand"
    assert metrics["sim_time_s"] == pytest.approx(0.5, abs=0.01)
    assert metrics["fell"] is False
    assert _files(package) == before  # (bytecode and numba's caches aside)


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("VBDRAKE_CACHE", str(tmp_path / "mine"))
    assert resources.cache_dir("targets") == tmp_path / "mine" / "targets"
    assert (tmp_path / "mine" / "targets").is_dir()
    monkeypatch.delenv("VBDRAKE_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert resources.cache_dir() == tmp_path / "xdg" / "vbdrake"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # XDG: absolute paths only
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert resources.cache_dir() == tmp_path / "home" / ".cache" / "vbdrake"


def test_marker_textures_made_at_run_time_go_to_the_cache(monkeypatch, tmp_path):
    import cv2

    from vbdrake.servo.features import TARGETS_DIR, PosterConfig, make_marker_texture, marker_texture

    monkeypatch.setenv("VBDRAKE_CACHE", str(tmp_path))
    committed = marker_texture(PosterConfig())  # the default poster's: shipped in models/targets
    assert committed.parent == TARGETS_DIR == resources.targets_dir()
    assert np.array_equal(cv2.imread(str(committed), cv2.IMREAD_GRAYSCALE),
                          make_marker_texture(PosterConfig()))
    before = _files(TARGETS_DIR)
    other = PosterConfig(marker_id=3)
    made = marker_texture(other)
    assert made.parent == tmp_path / "targets"
    assert np.array_equal(cv2.imread(str(made), cv2.IMREAD_GRAYSCALE), make_marker_texture(other))
    assert marker_texture(other) == made and _files(TARGETS_DIR) == before
    assert [p.name for p in made.parent.iterdir()] == [made.name]  # no temporary file left


def test_a_scenario_file_of_ones_own_loads_by_path(tmp_path):
    from vbdrake.scenarios import load_scenario

    path = tmp_path / "my-stand.yaml"
    path.write_text((resources.diagrams_dir() / "humanoid-stand.yaml").read_text())
    scenario = load_scenario(str(path), ["duration=0.5"])
    assert scenario.name == "my-stand" and scenario.kind == "humanoid"
    assert scenario.duration == 0.5
