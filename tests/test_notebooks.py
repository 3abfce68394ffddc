"""Every tutorial notebook runs, is registered here, and is committed without outputs.

Jupyter is not needed: a notebook is nbformat 4 JSON. Its code cells (without the cells that
start with an IPython magic, ``%`` or ``!``, or are tagged ``skip-test``) are written to one
script, run in a subprocess (``sys.executable``) from the notebook's folder with
``VBDRAKE_NOTEBOOK_TEST=1`` (the notebook shortens its run; it checks its own results with
asserts) and ``MPLBACKEND=Agg``. The script is executed as a kernel runs cells: its
``__main__`` has no ``__file__``, so the processes a notebook starts with multiprocessing's
spawn or forkserver (a campaign's process pool) do not import it again.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TUTORIALS_DIR = ROOT / "tutorials"
# Every tutorials/*.ipynb, run by test_notebook_runs.
NOTEBOOKS = ["01_reduced_walking.ipynb", "02_campaigns.ipynb", "03_rough_terrain.ipynb",
             "04_visual_servoing.ipynb", "05_planner.ipynb", "06_mission.ipynb",
             "build_a_diagram.ipynb"]
SKIP_TAG = "skip-test"
TIMEOUT_S = 300


def load(name: str) -> dict:
    return json.loads((TUTORIALS_DIR / name).read_text(encoding="utf-8"))


def source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def is_magic(line: str) -> bool:
    return line.lstrip().startswith(("%", "!"))


def notebook_script(nb: dict) -> str:
    """The notebook's code cells as one script: cells starting with a magic or tagged
    ``skip-test`` left out, any other magic line commented out."""
    parts = []
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        src = source(cell)
        first = next((line for line in src.splitlines() if line.strip()), "")
        if not first or is_magic(first) or SKIP_TAG in cell.get("metadata", {}).get("tags", []):
            continue
        lines = [f"# {line}" if is_magic(line) else line for line in src.splitlines()]
        parts.append("\n".join(lines))
    return "\n\n\n".join(parts) + "\n"


def test_notebook_script_skips_magics_and_tagged_cells():
    nb = {"cells": [
        {"cell_type": "markdown", "metadata": {}, "source": ["# title"]},
        {"cell_type": "code", "metadata": {}, "source": ["%matplotlib inline\n", "x = 1"]},
        {"cell_type": "code", "metadata": {}, "source": "!pip install vbdrake"},
        {"cell_type": "code", "metadata": {"tags": [SKIP_TAG]}, "source": ["x = 2"]},
        {"cell_type": "code", "metadata": {}, "source": ["y = 3\n", "%time z = 4"]},
    ]}
    assert notebook_script(nb) == "y = 3\n# %time z = 4\n"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs(name: str, tmp_path: Path):
    script = tmp_path / f"{Path(name).stem}.py"
    script.write_text(notebook_script(load(name)), encoding="utf-8")
    env = dict(os.environ, VBDRAKE_NOTEBOOK_TEST="1", MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    run = f"exec(compile(open({str(script)!r}).read(), {str(script)!r}, 'exec'))"
    proc = subprocess.run([sys.executable, "-c", run], cwd=TUTORIALS_DIR, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    if proc.returncode != 0:
        pytest.fail(f"{name} (as {script}) exited with {proc.returncode}\n--- stderr\n"
                    f"{proc.stderr}\n--- stdout (end)\n{proc.stdout[-3000:]}", pytrace=False)


def test_every_notebook_is_registered():
    found = sorted(p.name for p in TUTORIALS_DIR.glob("*.ipynb"))
    assert found, f"no notebooks in {TUTORIALS_DIR}"
    missing = [n for n in found if n not in NOTEBOOKS]
    assert not missing, f"{missing} in tutorials/ but not in tests/test_notebooks.py NOTEBOOKS"
    gone = [n for n in NOTEBOOKS if not (TUTORIALS_DIR / n).is_file()]
    assert not gone, f"NOTEBOOKS lists {gone}, not in tutorials/"


@pytest.mark.parametrize("path", sorted(TUTORIALS_DIR.glob("*.ipynb")), ids=lambda p: p.name)
def test_notebook_is_stripped(path: Path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert nb.get("nbformat") == 4, f"{path.name}: not an nbformat 4 notebook"
    dirty = [i for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"
             and (c.get("outputs") or c.get("execution_count") is not None)]
    assert not dirty, (f"{path.name}: code cells {dirty} have outputs or an execution count; "
                       f"clear them before committing")
