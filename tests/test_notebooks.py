"""The classroom notebooks (notebooks/*.ipynb): stripped in git, and they run.

Each notebook is executed top to bottom with nbclient in a fresh kernel, from
notebooks/ (as a student opens it); a cell that raises (every notebook asserts what it
shows against the paper or the lead) fails the test. PPO trains on a tiny budget here
(``AMR_GYM_NOTEBOOK_TIMESTEPS``). The notebooks that take more than ~20 s are slow.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
#: The notebooks, and whether they run in the slow suite (over ~20 s each here).
EXPECTED = {
    "01_identify.ipynb": True,
    "02_design_lead.ipynb": False,
    "03_train_ppo.ipynb": True,
    "04_grade.ipynb": True,
}
#: The PPO notebook's budget in the tests: one rollout of the shipped config (32 x 128).
TEST_TIMESTEPS = 4096


def test_every_notebook_is_listed():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_outputs_are_stripped(name):
    data = json.loads((NOTEBOOKS / name).read_text(encoding="utf-8"))
    assert data["nbformat"] == 4
    for i, cell in enumerate(data["cells"]):
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [], f"{name} cell {i} has outputs: strip them"
            assert cell["execution_count"] is None, f"{name} cell {i} has an execution count"
        assert not cell.get("attachments"), f"{name} cell {i} has attachments"
        assert set(cell["metadata"]) <= {"tags"}, f"{name} cell {i}: metadata {cell['metadata']}"


def _execute(name: str, monkeypatch) -> float:
    nbformat = pytest.importorskip("nbformat", reason="the docs extra: pip install -e '.[docs]'")
    nbclient = pytest.importorskip("nbclient", reason="the docs extra: pip install -e '.[docs]'")
    monkeypatch.setenv("AMR_GYM_NOTEBOOK_TIMESTEPS", str(TEST_TIMESTEPS))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    notebook = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(
        notebook,
        timeout=900,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    start = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - start
    print(f"{name}: {elapsed:.1f} s")
    return elapsed


@pytest.mark.parametrize("name", [n for n, slow in EXPECTED.items() if not slow])
def test_notebook_runs(name, monkeypatch):
    _execute(name, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n, slow in EXPECTED.items() if slow])
def test_long_notebook_runs(name, monkeypatch):
    _execute(name, monkeypatch)
