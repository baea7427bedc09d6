"""The notebooks run headless, top to bottom, on a small budget, and are committed without outputs."""

import pathlib

import jax
import nbformat
import pytest
from nbclient import NotebookClient

_NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
  assert [p.name for p in _NOTEBOOKS] == ["01_reproduce_paper.ipynb", "02_pso_vs_gradient.ipynb", "03_upper_body.ipynb"]


@pytest.mark.parametrize("path", _NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path):
  nb = nbformat.read(path, as_version=4)
  for cell in nb.cells:
    if cell.cell_type == "code":
      assert cell.outputs == [] and cell.execution_count is None


@pytest.mark.end_to_end
@pytest.mark.skipif(jax.config.jax_enable_x64, reason="the notebooks run in the default precision")
@pytest.mark.parametrize("path", _NOTEBOOKS, ids=lambda p: p.stem)
def test_runs_top_to_bottom(path, monkeypatch):
  monkeypatch.setenv("PITCHJAX_QUICK", "1")
  monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend shows the figures
  nb = nbformat.read(path, as_version=4)
  # A failing cell raises CellExecutionError with the cell's traceback.
  NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
  shown = [mime for cell in nb.cells for out in cell.get("outputs", []) for mime in out.get("data", {})]
  assert shown.count("image/png") >= 3  # the figures (and, in 02, the convergence plot)
