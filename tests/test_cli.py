"""The command line: its output, its files, and one line and exit code 2 for bad input."""

import gc
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import jax
import numpy as np
import pytest

import pitchjax
from pitchjax import cli, paper, plots, results, timings

_OPTIMUM = str(pathlib.Path(__file__).resolve().parent / "data" / "optimum_27149.json")  # the paper's best known
_KEYS = {"ball_velocity", "ball_speed", "ball_speed_mph", "release_angles_deg", "timings"}


def test_simulate_paper_prints_and_writes_json(tmp_path, capsys, arm):
  out = tmp_path / "out.json"
  assert cli.main(["simulate", "--json", str(out)]) == 0
  text = capsys.readouterr().out
  doc = json.loads(out.read_text())
  assert _KEYS <= doc.keys()
  assert set(doc["release_angles_deg"]) == set(arm.joints)
  assert doc["timings"] == pitchjax.paper_timings().to_dict()
  # The JSON holds what the library computes ...
  traj = pitchjax.simulate(arm, pitchjax.paper_timings())
  np.testing.assert_allclose(doc["ball_velocity"], traj.ball_vel[-1], rtol=1e-6)
  assert doc["ball_speed"] == pytest.approx(float(np.linalg.norm(traj.ball_vel[-1])), rel=1e-6)
  assert doc["ball_speed_mph"] == pytest.approx(doc["ball_speed"] / 0.44704)
  # ... and the table shows it beside the paper's numbers.
  assert f"{doc['ball_speed']:.2f}" in text and f"{paper.BALL_SPEED:.2f}" in text
  for name in arm.joints:
    assert name in text
  # The flight to the plate, as flight.report has it, and its table.
  want = results.flight_report(arm, traj)
  for key in ("release_speed", "release_spin_rate", "plate_x", "plate_z", "time_to_plate_s", "zone_miss_m"):
    assert doc["flight"][key] == pytest.approx(want[key], rel=1e-5), key
  assert doc["flight"]["strike"] == want["strike"]
  assert "Flight to the plate" in text and f"release_speed {doc['flight']['release_speed']:.1f} mph" in text


def test_simulate_accepts_a_saved_result(tmp_path, capsys):
  first, second = tmp_path / "a.json", tmp_path / "b.json"
  assert cli.main(["simulate", "--json", str(first)]) == 0
  assert cli.main(["simulate", "--timings", str(first), "--json", str(second)]) == 0
  capsys.readouterr()
  assert json.loads(first.read_text())["ball_velocity"] == json.loads(second.read_text())["ball_velocity"]


def _timing_file(tmp_path, text):
  path = tmp_path / "t.json"
  path.write_text(text)
  return str(path)


_GOOD_ON = [0.0145, 0.0033, 0.0137, 0.0, 0.0017, 0.0048, 0.029]
_GOOD_OFF = [0.0509, 0.06, 0.0491, 0.0, 0.036, 0.0111, 0.0396]


@pytest.mark.parametrize(
  "make_args, message",
  [
    (lambda p: ["simulate", "--timings", str(p / "missing.json")], "no such file"),
    (lambda p: ["simulate", "--timings", _timing_file(p, "not json")], "not JSON"),
    (lambda p: ["simulate", "--timings", _timing_file(p, '{"a": 1}')], "not a timing file"),
    (
      lambda p: ["simulate", "--timings", _timing_file(p, json.dumps({"t_on": _GOOD_ON[:6], "t_off": _GOOD_OFF}))],
      "t_on has 6 numbers and t_off 7",
    ),
    (
      lambda p: [
        "simulate",
        "--timings",
        _timing_file(p, json.dumps({"t_on": _GOOD_ON[:6], "t_off": _GOOD_OFF[:6]})),
      ],
      "paper model has 14 numbers",
    ),
    (
      lambda p: [
        "simulate",
        "--timings",
        _timing_file(p, json.dumps({"t_on": [float("nan")] * 7, "t_off": _GOOD_OFF})),
      ],
      "finite",
    ),
    (
      lambda p: [
        "simulate",
        "--timings",
        _timing_file(p, json.dumps({"t_on": [-0.01] + _GOOD_ON[1:], "t_off": _GOOD_OFF})),
      ],
      ">= 0",
    ),
    (
      lambda p: ["simulate", "--timings", _timing_file(p, json.dumps({"t_on": _GOOD_OFF, "t_off": _GOOD_ON}))],
      "t_on > t_off",
    ),
    (lambda p: ["simulate", "--integrator", "leapfrog"], "invalid choice"),
    (lambda p: ["simulate", "--dt", "fast"], "invalid float"),
    (lambda p: ["simulate", "--dt", "-1"], "dt must be"),
    (lambda p: ["simulate", "--json", str(p / "nowhere" / "out.json")], "no folder"),
    (lambda p: ["fly"], "invalid choice"),
  ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make_args, message):
  assert cli.main(make_args(tmp_path)) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and err.startswith("pitchjax: error:") and message in err
  assert "Traceback" not in err
  assert list(tmp_path.glob("*.json")) == list(tmp_path.glob("t.json"))  # no result written


def test_console_script_exit_code(tmp_path):
  bad = _timing_file(tmp_path, json.dumps({"t_on": _GOOD_ON, "t_off": _GOOD_OFF[:-1] + [0.0]}))
  run = subprocess.run(
    [sys.executable, "-m", "pitchjax.cli", "simulate", "--timings", bad], capture_output=True, text=True, check=False
  )
  assert run.returncode == 2
  assert run.stderr.strip().splitlines()[-1] == "pitchjax: error: t_on > t_off for MTG W_FLX (0.029 s > 0 s)"
  assert "Traceback" not in run.stderr


@pytest.mark.end_to_end  # a console-script child: once, in the default pass
def test_the_command_line_and_the_default_model_import_neither_mjx_nor_matplotlib():
  # Each is imported where it is used (MJX's dynamics, a figure): on an H200's host a third of a warm run's start.
  code = (
    "import sys, pitchjax, pitchjax.cli; pitchjax.load_model(); pitchjax.load_model('upper-body');"
    "print(sorted(m for m in ('mujoco.mjx', 'matplotlib') if m in sys.modules))"
  )
  run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert run.stdout.strip() == "[]"


def _own_cache(tmp_path):
  """The environment of a console-script child whose compilation cache is its own, under ``tmp_path/cache/pitchjax``
  (no cache chosen): the console script caches every program, and two CI runs in which a child wrote into the test
  process's cache aborted inside XLA in a later float64 test (why was not shown)."""
  env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
  env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
  return env


@pytest.mark.end_to_end  # a console-script child: once, in the default pass
def test_console_script_ends_quietly_when_its_reader_closes(tmp_path):
  # `pitchjax simulate | head -1`: the reader gone before the table is written.
  read, write = os.pipe()
  os.close(read)
  run = subprocess.run(
    [sys.executable, "-m", "pitchjax.cli", "simulate"],
    stdout=write,
    stderr=subprocess.PIPE,
    text=True,
    env=_own_cache(tmp_path),
    check=False,
  )
  os.close(write)
  assert run.returncode == 1
  assert run.stderr == ""


@pytest.mark.end_to_end
def test_console_script_keeps_compiled_programs(tmp_path):
  # The console script keeps JAX's compilation cache under $XDG_CACHE_HOME/pitchjax (no cache chosen);
  # main(), called in this process, leaves JAX's configuration alone.
  out = tmp_path / "ball.json"
  subprocess.run(
    [sys.executable, "-m", "pitchjax.cli", "simulate", "--json", str(out)], env=_own_cache(tmp_path), check=True
  )
  assert out.exists()
  assert any((tmp_path / "cache" / "pitchjax" / "jax").iterdir())
  assert cli.main(["simulate", "--json", str(out)]) == 0
  assert jax.config.jax_compilation_cache_dir == os.environ.get("JAX_COMPILATION_CACHE_DIR")


def test_the_console_scripts_cache_keeps_every_program(tmp_path, monkeypatch):
  # Programs that compile in under JAX's default second too (a warm run recompiled 187 of them: docs/speed.md),
  # unless the user has set that threshold; a cache the user chose is left as it is, threshold and all.
  monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
  names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
  before = {n: getattr(jax.config, n) for n in names}
  try:
    for chosen, user_min, want in ((None, None, 0.0), (None, "2", 2.0), ("/elsewhere", None, 1.0)):
      if user_min is None:
        monkeypatch.delenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", raising=False)
      else:
        monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", user_min)
      jax.config.update(names[0], chosen)
      jax.config.update(names[1], 1.0 if user_min is None else float(user_min))  # as JAX reads it at import
      cli._use_compilation_cache()
      assert jax.config.jax_compilation_cache_dir == (chosen or str(tmp_path / "pitchjax" / "jax"))
      assert jax.config.jax_persistent_cache_min_compile_time_secs == want
  finally:
    for n, v in before.items():
      jax.config.update(n, v)


_TINY = ["--preset", "matlab", "--method", "pso", "--swarm-size", "8", "--max-iterations", "3"]


@pytest.mark.end_to_end
def test_optimize_writes_result_trajectory_and_plots_then_renders_and_repeats(tmp_path, capsys):
  """One tiny run checked for everything it writes (CLI runs are slow to compile: one serves all)."""
  run = tmp_path / "run"
  assert cli.main(["optimize", *_TINY, "--seed", "1", "--out", str(run), "--plots"]) == 0
  text = capsys.readouterr().out
  doc = json.loads((run / "result.json").read_text())
  assert set(doc["timings"]) == {"t_on", "t_off"} and len(doc["timings"]["t_on"]) == 7
  assert {"ball_velocity", "cost", "feasible", "constraints", "history", "stages", "config", "environment"} <= set(doc)
  assert doc["config"]["swarm_size"] == 8 and doc["config"]["seed"] == 1 and doc["dynamics"] == "chain"
  assert doc["n_rollouts"] == 8 * 4  # the initial swarm and 3 iterations
  assert doc["stages"][0]["exit_flag"] == 0 and doc["environment"]["versions"]["jax"]
  traj = np.load(run / "trajectory.npz")
  np.testing.assert_allclose(traj["ball_vel"][-1], doc["ball_velocity"], rtol=1e-5)
  assert "Table IV" in text and "Table V" in text
  assert not list(run.glob("*.tmp"))
  assert {p.name for p in run.glob("*.png")} == {f"{n}.png" for n in plots.FIGURES}
  render = ["render", str(run / "result.json"), "--out", str(run / "pitch.gif"), "--frames", "4"]
  assert cli.main([*render, "--flight-frames", "2"]) == 0
  line = capsys.readouterr().out.strip().splitlines()[-1]
  assert line.startswith(f"wrote {run / 'pitch.gif'}: 6 frames drawn by ")  # 4 of the arm, 2 of the flight
  assert (run / "pitch.gif").read_bytes()[:6] == b"GIF89a"
  # The same seed again: the same result.
  assert cli.main(["optimize", *_TINY, "--seed", "1", "--out", str(tmp_path / "again")]) == 0
  capsys.readouterr()
  again = json.loads((tmp_path / "again" / "result.json").read_text())
  assert again["timings"] == doc["timings"] and again["ball_velocity"] == doc["ball_velocity"]


@pytest.mark.parametrize(
  "args, message",
  [
    (["--swarm-size", "-3"], "swarm_size"),
    (["--method", "anneal"], "method must be stages of"),
    (["--method", "pso+sample"], "the sample stage comes first"),
    (["--width", "-1"], "width"),
    (["--preset", "fastest"], "invalid choice"),
    (["--seed", "x"], "invalid int"),
    (["--restarts", "0"], "restarts"),
    (["--initial-sample", "-5"], "initial_sample"),
    (["--parallel-swarms", "0"], "parallel_swarms"),
    (["--function-tolerance", "0"], "function_tolerance"),
    (["--release", "elbow=a:b"], "--release takes ANGLE=LO:HI"),
    (["--release", "elbow"], "--release takes ANGLE=LO:HI"),
    (["--release", "elbow=30:20"], "lower <= upper"),
    (["--release", "knee=0:10"], "release limits name ['knee']"),
    (["--preset", "cmaes", "--held-off", "IR,KNEE"], "no MTG 'KNEE' in the paper model"),
    (["--preset", "cmaes", "--held-off", "IR,"], "no MTG '' in the paper model"),
    (["--held-off", "IR"], "needs a cmaes stage"),
    (["--off-window", "0.05"], "needs a cmaes stage"),
    (["--preset", "cmaes", "--off-window", "1"], "off_window must be a fraction"),
    (["--method", "patternsearch", "--start-from", "nowhere.json"], "no such file: nowhere.json"),
    (["--start-from", _OPTIMUM], "begins with patternsearch or gradient"),
    (["--method", "gradient", "--model", "upper-body", "--start-from", _OPTIMUM], "has 40 timings, got 14"),
  ],
)
def test_optimize_bad_options(tmp_path, capsys, args, message):
  assert cli.main(["optimize", *args, "--out", str(tmp_path / "run")]) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and message in err
  assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("preset", pitchjax.solve.PRESETS)
def test_tradeoff_searches_with_the_preset_given(monkeypatch, capsys, preset):
  seen = []

  def tradeoff(model, component, limits, config, **kwargs):
    seen.append(config)
    raise ValueError("stopped before the first search")

  monkeypatch.setattr(cli.studies, "tradeoff", tradeoff)
  assert cli.main(["tradeoff", "--preset", preset, "--seed", "3", "--budget", "500"]) == 2
  assert "stopped before the first search" in capsys.readouterr().err
  assert seen == [pitchjax.solve.preset(preset, seed=3, budget=500)]


def test_tradeoff_starts_its_searches_from_the_points_given(monkeypatch, capsys):
  seen = []

  def tradeoff(model, component, limits, config, **kwargs):
    seen.append(config)
    raise ValueError("stopped before the first search")

  monkeypatch.setattr(cli.studies, "tradeoff", tradeoff)
  args = ["tradeoff", "--method", "patternsearch", "--polish", "2", "--start-from", _OPTIMUM, _OPTIMUM]
  assert cli.main(args) == 2
  assert "stopped before the first search" in capsys.readouterr().err
  x = tuple(np.asarray(timings.as_array(timings.load(_OPTIMUM))).tolist())
  assert seen == [pitchjax.solve.preset("default", method="patternsearch", polish=2, start_points=(x, x))]


@pytest.mark.parametrize(
  "args, message",
  [
    (["--start-from", _OPTIMUM], "begins with patternsearch or gradient"),
    (["--method", "patternsearch", "--model", "upper-body", "--start-from", _OPTIMUM], "has 40 timings, got 14"),
  ],
)
def test_tradeoff_refuses_start_points_it_cannot_use_in_one_line(capsys, args, message):
  assert cli.main(["tradeoff", *args]) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and message in err


def test_an_interrupted_tradeoff_says_so_and_where_it_goes_on_from(monkeypatch, tmp_path, capsys):
  def tradeoff(model, component, limits, config, *, progress, **kwargs):
    progress("searches", 0, 3, 8, 0.1)
    signal.raise_signal(signal.SIGTERM)
    progress("searches", 1, 3, 16, 0.2)  # raises, if the handler has not yet
    pytest.fail("the signal did not stop the front")

  def unhandled(signum, frame):  # the handler before the command's (without one, SIGTERM would end pytest)
    pytest.fail("the command left SIGTERM to the handler it found")

  monkeypatch.setattr(cli.studies, "tradeoff", tradeoff)
  out = tmp_path / "front"
  previous = signal.signal(signal.SIGTERM, unhandled)
  try:
    assert cli.main(["tradeoff", "--out", str(out)]) == 128 + signal.SIGTERM
  finally:
    signal.signal(signal.SIGTERM, previous)
  last = capsys.readouterr().err.splitlines()[-1]
  assert last == f"pitchjax: interrupted: the same command goes on from {out / 'searches'}"
  assert not (out / "front.md").exists()


@pytest.mark.end_to_end
def test_a_band_at_release_is_a_constraint_of_the_run_and_of_its_result(tmp_path, capsys):
  # Elbow -5 to -4 deg at release: no pitch of the tiny run meets it; the result says by how much it misses.
  run = tmp_path / "run"
  assert cli.main(["optimize", *_TINY, "--release", "elbow=-5:-4", "--out", str(run)]) == 0
  capsys.readouterr()
  doc = json.loads((run / "result.json").read_text())
  assert doc["config"]["release_limits"] == {"elbow": [-5.0, -4.0]}
  excess = doc["release_angles_deg"]["elbow"] + 4.0
  assert excess > 0 and not doc["feasible"]
  violation = doc["constraints"]["release_violation_deg"]
  assert list(violation) == list(pitchjax.load_model().joints)  # the paper's arm: its joints alone, no trunk tilt
  np.testing.assert_allclose(list(violation.values()), [0, 0, 0, excess, 0], atol=1e-3)
  assert "elbow at release <= -4 deg" in doc["constraints"]["active"]


def test_a_budget_below_the_first_batch_says_what_would_run(tmp_path, capsys):
  # The default's first batch is a swarm's sample of 2000: nothing can be evaluated under 300.
  assert cli.main(["optimize", "--budget", "300", "--out", str(tmp_path / "run")]) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and "budget (300 rollouts)" in err and "at least 2000" in err
  assert not (tmp_path / "run" / "result.json").exists()


@pytest.mark.parametrize(
  "args, message",
  [
    (["optimize", "--plots"], "--out"),
    (["render", "missing.json"], "no such file"),
    (["render", "{paper}", "--out", "pitch.mp4"], ".gif or .png"),
    (["render", "{paper}", "--frames", "1"], "frames"),
    (["render", "{paper}", "--flight-frames", "-1"], "flight-frames"),
    (["render", "{paper}", "--camera", "top"], "invalid choice"),
  ],
)
def test_plots_and_render_bad_options(tmp_path, capsys, args, message):
  paper_json = tmp_path / "paper.json"
  paper_json.write_text(json.dumps(pitchjax.paper_timings().to_dict()))
  args = [a.replace("{paper}", str(paper_json)) for a in args]
  assert cli.main(args) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and message in err


@pytest.mark.parametrize(
  "args",
  [
    ["optimize", *_TINY, "--out", "/proc/nope"],
    ["simulate", "--json", "/proc/x.json"],
    ["render", "{paper}", "--out", "/proc/pitch.gif"],
  ],
)
def test_unwritable_outputs_fail_before_any_work(tmp_path, capsys, args):
  paper_json = tmp_path / "paper.json"
  paper_json.write_text(json.dumps(pitchjax.paper_timings().to_dict()))
  assert cli.main([a.replace("{paper}", str(paper_json)) for a in args]) == 2
  captured = capsys.readouterr()
  assert captured.err.count("\n") == 1 and "cannot write" in captured.err
  assert captured.out == ""  # nothing simulated, nothing planned


def test_a_second_run_on_a_folder_in_use_is_refused(tmp_path, capsys):
  with cli._lock(str(tmp_path)):
    assert cli.main(["optimize", *_TINY, "--out", str(tmp_path)]) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and "being written by another run" in err


@pytest.mark.end_to_end
def test_a_failed_write_at_the_end_saves_to_a_fallback(tmp_path, capsys, monkeypatch):
  real = cli._write_result

  def failing(folder, doc, traj):
    if folder == str(tmp_path):
      raise PermissionError(13, "Permission denied")
    return real(folder, doc, traj)

  monkeypatch.setattr(cli, "_write_result", failing)
  monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
  (tmp_path / "tmp").mkdir()
  assert cli.main(["optimize", *_TINY, "--out", str(tmp_path)]) == 2
  last = capsys.readouterr().err.splitlines()[-1]  # after the progress lines
  assert last.startswith(f"pitchjax: error: cannot write to {tmp_path} (Permission denied); the result is in ")
  fallback = pathlib.Path(last.rsplit(" ", 1)[-1])
  assert json.loads((fallback / "result.json").read_text())["config"]["swarm_size"] == 8
  assert (fallback / "trajectory.npz").exists()


@pytest.mark.end_to_end
def test_plan_and_budget(tmp_path, capsys):
  assert cli.main(["optimize", *_TINY, "--restarts", "2", "--budget", "50", "--out", str(tmp_path)]) == 0
  lines = capsys.readouterr().out.splitlines()
  # Two swarms of 8 for at most 4 generations each: 64 rollouts, capped at 50.
  assert lines[0].startswith("plan: 2 swarm(s) of 8 (at most 64): at most 50 rollouts (the budget), ")
  assert "rollouts/s measured here" in lines[0]
  doc = json.loads((tmp_path / "result.json").read_text())
  assert doc["budget_spent"] and not doc["interrupted"] and doc["n_rollouts"] == 48  # the next batch of 8 would pass
  assert doc["stages"][-1]["reason"] == "budget" and doc["stages"][-1]["exit_flag"] == -1


# Swarms with a sample and a penalty, then pattern search: a unit of every kind.
_RESUMABLE = [
  *("--preset", "matlab", "--method", "pso+patternsearch", "--swarm-size", "8", "--max-iterations", "4"),
  *("--restarts", "4", "--initial-sample", "16", "--penalty", "1", "--seed", "2"),
]


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped exception, printed
def test_a_signal_whose_exception_python_drops_stops_the_run_at_its_next_iteration():
  # SIGTERM handled inside a garbage collector's callback, as happened under JAX's (CI, 2026-12-24): Python prints
  # the handler's KeyboardInterrupt and drops it; the run's progress callback raises it again.
  def collecting(phase, info):
    if phase == "start":
      signal.raise_signal(signal.SIGTERM)  # to this thread: C's handler has run when it returns
      for _ in range(10_000):  # bytecode for the interpreter to run Python's handler at, inside this callback
        pass

  calls = []
  with cli._interrupts() as signals:
    progress = cli._checked(lambda *args: calls.append(args), signals)
    progress("pso", 0, 1.0, 8, 0.1)
    gc.callbacks.append(collecting)
    try:
      gc.collect()
    except KeyboardInterrupt:
      pytest.fail("the handler ran outside the collector's callback: nothing was dropped")
    finally:
      gc.callbacks.remove(collecting)
    assert signals[-1] == signal.SIGTERM
    with pytest.raises(KeyboardInterrupt):
      progress("pso", 1, 1.0, 16, 0.2)
  assert calls == [("pso", 0, 1.0, 8, 0.1)]


@pytest.mark.end_to_end
def test_an_interrupted_run_writes_its_best_and_resumes_to_the_same_result(tmp_path, capsys):
  whole, cut = tmp_path / "whole", tmp_path / "cut"
  assert cli.main(["optimize", *_RESUMABLE, "--out", str(whole)]) == 0
  assert not (whole / "checkpoint.json").exists()  # a finished run leaves none
  # The same run, stopped by SIGTERM once its first swarm is checkpointed.
  env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
  proc = subprocess.Popen(
    [sys.executable, "-m", "pitchjax.cli", "optimize", *_RESUMABLE, "--out", str(cut)],
    env=env,
    stdout=subprocess.DEVNULL,
    stderr=subprocess.PIPE,
    text=True,
  )
  while not (cut / "checkpoint.json").exists() and proc.poll() is None:
    time.sleep(0.05)
  proc.send_signal(signal.SIGTERM)
  err = proc.communicate(timeout=120)[1]
  assert proc.returncode == 128 + signal.SIGTERM, err
  last = err.splitlines()[-1]  # after the progress lines
  assert last.startswith("pitchjax: interrupted: wrote the best point so far to ") and f"--resume {cut}" in last
  partial = json.loads((cut / "result.json").read_text())
  assert partial["interrupted"] and partial["stages"][-1]["reason"] == "interrupted"
  assert 0 < partial["n_rollouts"] < json.loads((whole / "result.json").read_text())["n_rollouts"]
  capsys.readouterr()
  assert cli.main(["optimize", "--resume", str(cut)]) == 0
  a, b = (json.loads((d / "result.json").read_text()) for d in (whole, cut))
  assert a["timings"] == b["timings"] and a["ball_velocity"] == b["ball_velocity"] and not b["interrupted"]
  assert a["n_rollouts"] == b["n_rollouts"]


def test_resume_needs_a_checkpoint_and_no_other_options(tmp_path, capsys):
  assert cli.main(["optimize", "--resume", str(tmp_path)]) == 2
  assert "no checkpoint.json" in capsys.readouterr().err
  assert cli.main(["optimize", "--resume", str(tmp_path), "--seed", "3"]) == 2
  assert "give it alone" in capsys.readouterr().err
