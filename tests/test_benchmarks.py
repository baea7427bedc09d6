"""The PSO-vs-gradient benchmark runs end to end on a small budget and writes its table and plot."""

import importlib.util
import pathlib

import jax
import pytest

_ROOT = pathlib.Path(__file__).resolve().parents[1]


def _load(name):
  spec = importlib.util.spec_from_file_location(name, _ROOT / "benchmarks" / f"{name}.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


@pytest.mark.end_to_end
@pytest.mark.skipif(jax.config.jax_enable_x64, reason="the benchmark runs in the default precision")
def test_pso_vs_gradient_quick(tmp_path):
  bench = _load("pso_vs_gradient")
  out, png = tmp_path / "table.md", tmp_path / "plot.png"
  rows = bench.main(["--quick", "--seeds", "1", "--out", str(out), "--plot", str(png)])
  assert [r["method"] for r in rows] == list(bench.METHODS)
  by = {r["method"]: r for r in rows}
  # The hybrids keep their second stage only if it is better than the swarm (same seed, same swarm).
  for hybrid in ("pso+patternsearch", "pso+gradient"):
    assert by[hybrid]["objective"] <= by["pso"]["objective"]
    assert by[hybrid]["cost"] > by["pso"]["cost"]  # the second stage is counted
  assert by["gradient"]["gradients"] > 0 and by["pso"]["gradients"] == 0
  text = out.read_text()
  assert all(f"| {m} | 0 |" in text for m in bench.METHODS)
  assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
