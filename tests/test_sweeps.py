"""Sweeps (``pitchjax.sweeps``): the spec's checks, resuming, and two processes giving one process's table."""

import os
import socket
import subprocess
import sys

import pytest

from pitchjax import cli, sweeps

# A sweep of four tiny searches: two groups (penalties) of two seeds side by side.
_TINY = """
name = "tiny"
preset = "matlab"
[config]
method = "pso"
swarm_size = 8
max_iterations = 3
[grid]
penalty = [0.3, 1.0]
seed = [0, 1]
"""


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


@pytest.mark.end_to_end
def test_a_sweep_resumes_and_two_processes_write_one_processs_table(tmp_path):
  spec = tmp_path / "tiny.toml"
  spec.write_text(_TINY)
  one = tmp_path / "one"
  rows = sweeps.run(sweeps.load_spec(spec), one)
  assert [r["name"] for r in rows] == [
    "penalty=0.3,seed=0",
    "penalty=0.3,seed=1",
    "penalty=1,seed=0",
    "penalty=1,seed=1",
  ]
  assert rows[0]["vx"] != rows[1]["vx"]  # the seeds differ: the rows are each its own search's
  # Resumed: every variant is read back, none run again.
  stamps = {p: p.stat().st_mtime_ns for p in one.glob("variants/*/result.json")}
  assert len(stamps) == 4 and sweeps.run(sweeps.load_spec(spec), one) == rows
  assert {p: p.stat().st_mtime_ns for p in one.glob("variants/*/result.json")} == stamps
  # Two processes, JAX's multi-process runtime on this machine: each its share, the same table.
  port, two = _free_port(), tmp_path / "two"
  cmd = [sys.executable, "-c", "from pitchjax import cli; cli.run()", "sweep", str(spec), "--out", str(two)]
  procs = [
    subprocess.Popen(
      [*cmd, "--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id", str(i)],
      stdout=subprocess.PIPE,
      stderr=subprocess.STDOUT,
      env=os.environ | {"JAX_PLATFORMS": "cpu"},
    )
    for i in range(2)
  ]
  for p in procs:
    output = p.communicate(timeout=600)[0].decode()
    assert p.returncode == 0, output
  ran = {p.parent.name for p in two.glob("variants/*/result.json")}
  assert len(ran) == 4
  by_process = [sweeps.read_table(d / "sweep.csv") for d in (one, two)]
  for a, b in zip(*by_process, strict=True):
    assert {k: v for k, v in a.items() if k != "wall_time"} == {k: v for k, v in b.items() if k != "wall_time"}


@pytest.mark.parametrize(
  "spec, message",
  [
    ({"grid": {"seed": [0]}, "colour": 1}, "unknown sweep key 'colour'"),
    ({"grid": {"seed": [0]}, "variants": [{}]}, "either a"),
    ({}, "either a"),
    ({"grid": {"speed": [1]}}, "unknown variant key 'speed'"),
    ({"grid": {"height": [3.0]}}, "height must be"),
    ({"grid": {"bmi": [24], "mass": [80]}}, "bmi or mass"),
    ({"grid": {"bmi": [80]}}, "bmi must be"),
    ({"grid": {"swarm_size": [-1]}}, "swarm_size"),
    ({"variants": [{"name": "a"}, {"name": "a", "seed": 1}]}, "two variants named 'a'"),
    ({"variants": []}, "non-empty list"),
  ],
)
def test_bad_specs_are_refused_before_any_search(spec, message):
  with pytest.raises(ValueError, match=message):
    sweeps.variants(spec)


def test_bmi_gives_the_mass_at_each_height():
  vs = sweeps.variants({"grid": {"height": [1.7, 2.0], "bmi": [25.0]}})
  assert [round(v.athlete.mass, 9) for v in vs] == [round(25 * 1.7**2, 9), 100.0]
  assert [v.name for v in vs] == ["height=1.7,bmi=25", "height=2,bmi=25"]


def test_cli_sweep_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
  (tmp_path / "s.toml").write_text("[grid]\nseed = [0]\n")
  for args, message in (
    (["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path)], "cannot read"),
    (["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path), "--num-processes", "2"], "go together"),
  ):
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
