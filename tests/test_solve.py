"""optimize(): the hybrid keeps pattern search only if it is better, and reports every stage."""

import dataclasses
import json
import pathlib
import sys
import threading

import jax
import numpy as np
import pytest

import pitchjax
from pitchjax import objective, search, solve, timings
from pitchjax.search import cmaes, swarm

_ROOT = pathlib.Path(__file__).resolve().parents[1]
# Swarms of a few dozen rollouts, on the objective of test_loads's tiny front (side by side, the same programs).
_TINY = solve.preset(
  "matlab", method="pso", swarm_size=8, max_iterations=3, initial_sample=16, penalty=0.3, budget=1000
)


@pytest.mark.end_to_end
def test_hybrid_improves_on_the_swarm_and_is_feasible(arm):
  r = solve.optimize(arm, solve.preset("matlab", swarm_size=8, max_iterations=5, seed=0))
  pso_stage, ps_stage = r.stages
  assert pso_stage["method"] == "pso" and ps_stage["method"] == "patternsearch"
  assert ps_stage["best_cost"] < pso_stage["best_cost"]  # pattern search's own end, strictly better than its start
  assert float(r.evaluation.cost) == pytest.approx(ps_stage["best_cost"], rel=1e-5)
  assert bool(objective.feasible_within_tolerance(r.evaluation))
  assert r.n_rollouts == pso_stage["rollouts"] + ps_stage["rollouts"]
  x = np.concatenate([r.timings.t_on, r.timings.t_off])
  assert np.all((x >= 0) & (x <= arm.definition.duration))
  # The optimum's trajectory, from the optimizer's own batch, is the one simulate gives (float32 round-off).
  traj = pitchjax.simulate(arm, r.timings, validate=False)
  for name in ("q", "qdot", "ball_vel", "mtg_torque"):
    np.testing.assert_allclose(getattr(r.trajectory, name), getattr(traj, name), rtol=1e-4, atol=1e-4, err_msg=name)
  np.testing.assert_array_equal(r.trajectory.ball_vel[-1], r.evaluation.ball_velocity)


@pytest.mark.end_to_end
def test_restarts_keep_the_best(arm):
  labels = []
  r = solve.optimize(
    arm,
    solve.preset("matlab"),
    progress=lambda stage, *_: labels.append(stage),
    method="pso",
    swarm_size=8,
    max_iterations=2,
    restarts=2,
    seed=3,
  )
  assert [s["method"] for s in r.stages] == ["pso 1/2", "pso 2/2"]
  assert list(dict.fromkeys(labels)) == [f"pso, {k}/2 swarms done" for k in range(3)]  # what the progress bar shows
  assert float(r.evaluation.cost) == pytest.approx(min(s["best_cost"] for s in r.stages), rel=1e-5)


@pytest.mark.end_to_end
def test_swarms_side_by_side_follow_their_own_paths(arm):
  config = solve.preset("matlab", method="pso", swarm_size=8, max_iterations=4, restarts=3, initial_sample=16, seed=1)
  one, two = (solve.optimize(arm, config, parallel_swarms=p) for p in (1, 2))
  by_name = [{s["method"]: s for s in r.stages} for r in (one, two)]
  assert by_name[0].keys() == by_name[1].keys() == {"pso 1/3", "pso 2/3", "pso 3/3"}
  for name, s in by_name[0].items():  # the same swarms, up to the round-off of another batch
    assert by_name[1][name]["rollouts"] == s["rollouts"] == 16 + 5 * 8  # its sample and its generations
    assert by_name[1][name]["best_cost"] == pytest.approx(s["best_cost"], rel=1e-4)
  assert one.n_rollouts == 3 * 16 + 3 * 5 * 8
  # Side by side, each generation is one batch of both slots; swarm 3 runs beside a stopped one.
  assert two.n_rollouts == 3 * 16 + 2 * 2 * 5 * 8
  assert [i for s, i, *_ in two.history if s == "pso"] == list(range(10))
  assert float(two.evaluation.cost) == pytest.approx(min(s["best_cost"] for s in two.stages), rel=1e-5)


@pytest.mark.end_to_end
def test_the_loop_on_the_device_runs_the_host_loops_swarms(arm):
  # The same swarms from the same keys, their generations inside lax.while_loop: the same ends, iterations and
  # rollouts (up to the round-off of another program), chunk after chunk (the stall ends one in its third).
  config = solve.preset("matlab", method="pso", swarm_size=8, max_iterations=60, restarts=2, initial_sample=16, seed=2)
  host = solve.optimize(arm, config, parallel_swarms=2)
  device = solve.optimize(arm, config, search_loop="device")
  for a, b in zip(host.stages, device.stages, strict=True):
    assert (a["method"], a["iterations"], a["rollouts"], a["exit_flag"]) == (
      b["method"],
      b["iterations"],
      b["rollouts"],
      b["exit_flag"],
    )
    assert b["best_cost"] == pytest.approx(a["best_cost"], rel=1e-5)
  assert device.n_rollouts == host.n_rollouts and max(s["iterations"] for s in host.stages) > 2 * swarm.DEVICE_CHUNK
  chunks = -(-max(s["iterations"] + 1 for s in host.stages) // swarm.DEVICE_CHUNK)
  assert [h[0] for h in device.history].count("pso") == chunks
  # A budget shortens the last chunk to what it leaves (both swarms still run at generation 30), then ends the run.
  assert min(s["iterations"] for s in host.stages) > 30
  capped = solve.optimize(arm, config, search_loop="device", budget=2 * 16 + 2 * 8 * 30 + 7)
  assert capped.budget_spent and capped.n_rollouts == 2 * 16 + 2 * 8 * 30


@pytest.mark.end_to_end
def test_initial_sample_starts_the_swarm_at_its_best(arm):
  r = solve.optimize(
    arm, solve.preset("matlab", initial_sample=20), method="pso", swarm_size=8, max_iterations=2, seed=3
  )
  (sample,) = [c for s, _, c, *_ in r.history if s == "initial sample"]
  assert [s["rollouts"] for s in r.stages] == [3 * 8 + 3 * 8]  # 20 rounded up to 3 swarms of 8; 3 generations
  assert r.n_rollouts == 6 * 8
  first = next(c for s, i, c, *_ in r.history if s == "pso" and i == 0)
  assert first == sample  # the initial swarm holds the sample's best


@pytest.mark.end_to_end
def test_penalized_swarms_then_pattern_search_from_several_ends(arm):
  config = solve.preset("matlab", swarm_size=8, max_iterations=4, restarts=3, initial_sample=16, seed=4)
  r = solve.optimize(arm, config, penalty=0.3, polish=2)
  swarms, polishes = r.stages[:3], r.stages[3:]
  assert [s["method"] for s in polishes] == ["patternsearch 1/2", "patternsearch 2/2"]
  # Each swarm's end is its best point by the paper's cost; pattern search polishes the best of them first, and
  # moves it (its end is its own iterate, not the run's best).
  assert polishes[0]["best_cost"] < min(s["best_cost"] for s in swarms)
  # The result is ranked by the paper's cost, not by the penalty the swarms searched.
  assert float(r.evaluation.cost) == pytest.approx(min(s["best_cost"] for s in r.stages), rel=1e-6)
  assert float(r.evaluation.cost) == pytest.approx(float(objective.walled_cost(r.evaluation)), rel=1e-6)


@pytest.mark.parametrize(
  "overrides, message",
  [
    ({"method": "sgd"}, "method"),
    ({"swarm_size": 1}, "swarm_size"),
    ({"seed": -1}, "seed"),
    ({"seed": True}, "seed"),
    ({"dt": 0}, "dt"),
    ({"initial_sample": -1}, "initial_sample"),
    ({"initial_sample": 1.5}, "initial_sample"),
    ({"function_tolerance": 0.0}, "function_tolerance"),
    ({"parallel_swarms": 0}, "parallel_swarms"),
    ({"penalty": 0.0}, "penalty"),
    ({"budget": 0}, "budget"),
    ({"polish": 0}, "polish"),
    ({"search_loop": "gpu"}, "search_loop"),
    ({"search_loop": "device", "restarts": 2, "parallel_swarms": 1}, "parallel_swarms"),
    ({"initial_mesh_size": 0}, "initial_mesh_size"),
    ({"method": "cmaes", "held_off": "IR"}, "held_off must be a sequence"),
    ({"method": "pso", "held_off": ("IR",)}, "needs a cmaes stage"),
    ({"method": "cmaes", "off_window": 1.0}, "off_window must be a fraction"),
    ({"method": "cmaes", "off_window": -0.1}, "off_window must be a fraction"),
    ({"method": "pso", "off_window": 0.05}, "needs a cmaes stage"),
    ({"method": "patternsearch", "start_points": [[0.0, 0.01], [0.0]]}, "non-empty list of timing vectors"),
    ({"method": "patternsearch", "start_points": []}, "non-empty list of timing vectors"),
    ({"method": "patternsearch", "start_points": [[0.0, np.nan]]}, "non-empty list of timing vectors"),
    ({"method": "pso", "start_points": [[0.0] * 14]}, "begins with patternsearch or gradient"),
  ],
)
def test_bad_configuration(overrides, message):
  with pytest.raises(ValueError, match=message):
    solve.preset("matlab", **overrides)
  with pytest.raises(ValueError, match="preset"):
    solve.preset("fast")


def test_the_results_rollout_compiles_on_a_thread_the_run_waits_for(arm, monkeypatch):
  # While the search runs, the result's rollout compiles on a thread (docs/speed.md, "A cold run's compiles"); the
  # run waits for it, and what goes wrong there is the result's own rollout's to raise: here it compiles itself.
  seen = []

  def compile_rollout(problem, batch=1):
    seen.append(threading.current_thread())
    raise RuntimeError("a compile that failed")

  monkeypatch.setattr(objective.Problem, "compile_rollout", compile_rollout)
  r = solve.optimize(arm, _TINY)
  assert len(seen) == 1 and seen[0] is not threading.main_thread()
  assert not seen[0].is_alive()  # joined
  assert np.isfinite(r.evaluation.cost) and r.trajectory.time[-1] == pytest.approx(arm.definition.duration)


def test_the_thread_compiles_in_the_runs_precision_and_on_its_device():
  # JAX's settings by context are a thread's own: the thread must compile what the run's own call would.
  seen = []

  class Problem:
    def compile_rollout(self):
      seen.append((jax.config.jax_enable_x64, jax.config.jax_default_device))

  device = jax.devices()[-1]
  with jax.enable_x64(not jax.config.jax_enable_x64), jax.default_device(device):
    x64 = jax.config.jax_enable_x64
    with solve._result_compiled_beside(Problem()):
      pass
  assert seen == [(x64, device)]


@pytest.mark.end_to_end
def test_searches_side_by_side_end_as_they_would_alone_and_take_warm_starts(arm):
  # The second search limits a load and holds the elbow at release in a band the first's optimum leaves: each row is
  # judged by its own search's limits and bands.
  band = {"elbow": (60.0, 70.0)}
  configs = [_TINY, dataclasses.replace(_TINY, seed=2, load_limits={"elbow_varus": 60.0}, release_limits=band)]
  seen = []
  runs = solve.SideBySide(arm, configs, lambda *a: seen.append(a))
  side = runs.run()
  assert seen[-1][:2] == (2, 2) and seen[-1][2] == sum(r.n_rollouts for r in side)
  # The limited search alone (the other's program would be one more to compile): the same path, stage by stage.
  alone = solve.optimize(arm, configs[1])
  assert [dict(s, wall_time=0) for s in side[1].stages] == [dict(s, wall_time=0) for s in alone.stages]
  np.testing.assert_array_equal(timings.as_array(side[1].timings), timings.as_array(alone.timings))
  assert float(side[1].evaluation.cost) == float(alone.evaluation.cost) and side[1].config == configs[1]
  elbow = [float(np.rad2deg(r.trajectory.q[-1, arm.joints.index("elbow")])) for r in side]
  outside = [max(0.0, e - 70.0, 60.0 - e) for e in elbow]
  assert outside[0] > 1.0 and np.all(side[0].evaluation.release == 0)  # held nowhere
  elbow_release = side[1].evaluation.release[arm.joints.index("elbow")]
  assert float(elbow_release) == pytest.approx(outside[1], abs=1e-3)
  # A warm start from the best known optimum: the result is at least as good, by its own limits.
  best = timings.as_array(timings.load(_ROOT / "tests" / "data" / "optimum_27149.json"))
  before = float(side[0].evaluation.cost)
  (after, untouched) = runs.polish({0: best}, "warm start 1")
  known = float(objective.walled_cost(objective.Problem(arm, penalty=0.3).eval(best[None]))[0])
  assert float(after.evaluation.cost) <= min(known, before)
  assert after.stages[-1]["method"] == "warm start 1" and after.n_rollouts > side[0].n_rollouts
  assert untouched.n_rollouts == side[1].n_rollouts


@pytest.mark.end_to_end
def test_searches_side_by_side_resume_each_from_its_checkpoint(arm):
  # Two searches of two swarms each, checkpointed; resumed from their states after the first swarm, they end where
  # the whole run ended, having run the second swarms only.
  configs = [dataclasses.replace(_TINY, restarts=2, seed=s) for s in (0, 3)]
  states, batches = ([], []), ([], [])
  whole = solve.SideBySide(arm, configs, lambda *a: batches[0].append(a), checkpoints=[s.append for s in states]).run()
  assert [len(s) for s in states] == [2, 2] and list(states[0][0]["finished"]) == ["pso 1/2"]
  assert [len(s[0]["stages"]) for s in states] == [1, 1]  # each state as it was then, not the run's list since
  firsts = [json.loads(json.dumps(s[0])) for s in states]  # as read back from a file
  resumed = solve.SideBySide(arm, configs, lambda *a: batches[1].append(a), resumes=firsts).run()
  for a, b in zip(whole, resumed, strict=True):
    np.testing.assert_array_equal(timings.as_array(a.timings), timings.as_array(b.timings))
    assert float(a.evaluation.cost) == float(b.evaluation.cost) and a.n_rollouts == b.n_rollouts
    assert [dict(s, wall_time=0) for s in a.stages] == [dict(s, wall_time=0) for s in b.stages]
  assert 0 < len(batches[1]) < len(batches[0])
  with pytest.raises(ValueError, match="search 0's resume is of another configuration"):
    solve.SideBySide(arm, configs, resumes=firsts[::-1])
  with pytest.raises(ValueError, match="one of checkpoints per configuration: 2 configurations, 1 checkpoints"):
    solve.SideBySide(arm, configs, checkpoints=[None])


@pytest.mark.parametrize(
  "configs, message",
  [
    ([], "at least one"),
    ([solve.Config(), solve.Config(swarm_size=10)], "seeds, load limits and release limits only"),
    ([solve.Config(search_loop="device")], "host"),
  ],
)
def test_side_by_side_refuses_what_it_cannot_run(arm, configs, message):
  with pytest.raises(ValueError, match=message):
    solve.SideBySide(arm, configs)


@pytest.mark.end_to_end
def test_cmaes_runs_side_by_side_as_alone_then_pattern_search(arm):
  # Three runs of population 4, each at most 3 generations: all side by side, or one at a time (each slot taking the
  # next run), each run ends where it ends alone (its own draws), its rows its own population's; then pattern search
  # from the best end, and the result the best point by the paper's cost.
  config = solve.preset("matlab", method="cmaes+patternsearch", restarts=3, swarm_size=4, max_iterations=3, seed=5)
  settings = {"penalty": 0.3, "initial_mesh_size": 1 / 64, "budget": 2000}
  together = solve.optimize(arm, config, **settings)
  alone = solve.optimize(arm, config, **settings, parallel_swarms=1)
  runs = {s["method"]: s for s in together.stages if s["method"].startswith("cmaes")}
  assert sorted(runs) == ["cmaes 1/3", "cmaes 2/3", "cmaes 3/3"]
  for s in alone.stages[:3]:
    beside = runs[s["method"]]
    assert s["iterations"] == beside["iterations"] and s["best_cost"] == pytest.approx(beside["best_cost"], rel=1e-9)
  assert all(s["rollouts"] == 4 * s["iterations"] and s["iterations"] <= 3 for s in runs.values())
  assert together.stages[3]["method"] == "patternsearch"
  assert float(together.evaluation.cost) == pytest.approx(min(s["best_cost"] for s in together.stages), rel=1e-6)


def test_the_cmaes_preset_is_the_default_with_cmaes_runs_for_its_swarms():
  c, d = solve.preset("cmaes", seed=3), solve.preset("default", seed=3)
  assert c.stages == ["cmaes", "patternsearch"] and d.stages == ["pso", "patternsearch"]
  assert dataclasses.replace(c, method=d.method, restarts=d.restarts) == d


def test_cmaes_after_a_sample_starts_each_run_at_one_of_its_points(arm, monkeypatch):
  # With a first step of 1e-9 of the box, a run's points are its start: each run's best is one of the sample's two
  # points that it hands on (the stage reads them as unit-box points exactly).
  monkeypatch.setattr(cmaes, "CMAES_SIGMA", 1e-9)
  states = []
  config = solve.preset("matlab", method="sample+cmaes", initial_sample=20, starts=2, restarts=2, swarm_size=4)
  solve.optimize(arm, config, max_iterations=1, penalty=0.3, checkpoint=states.append)
  starts = sorted(f for _, f in states[-1]["finished"]["sample"])
  ends = sorted(f for name, points in states[-1]["finished"].items() if name.startswith("cmaes") for _, f in points)
  assert ends == pytest.approx(starts, rel=1e-6)


@pytest.mark.end_to_end
@pytest.mark.parametrize("held_off", [(), ["IR", "W_FLX"]])
def test_cmaes_runs_hold_off_the_mtgs_they_are_told_to(arm, held_off):
  # Every point the runs evaluate has the held MTGs' pairs at (0, 0), so the best does; without, a random start
  # leaves no pair at 0. A list (TOML's, a checkpoint's JSON) is read as a tuple.
  config = solve.preset("matlab", method="cmaes", restarts=2, swarm_size=4, max_iterations=2, held_off=held_off)
  assert config.held_off == tuple(held_off)
  x = np.asarray(timings.as_array(solve.optimize(arm, config, penalty=0.3).timings))
  off = [arm.definition.mtgs.index(name) for name in held_off]
  pairs = off + [i + arm.n_timings // 2 for i in off]  # each held MTG's t_on and t_off
  assert np.all(x[pairs] == 0.0)
  assert np.all(np.delete(x, pairs) != 0.0)
  with pytest.raises(ValueError, match="no MTG 'KNEE' in the paper model"):
    solve.optimize(arm, config, held_off=("KNEE",))


@pytest.mark.end_to_end
def test_cmaes_runs_read_a_window_shorter_than_off_window_as_off(arm):
  # Every run's end (a point it evaluated) has each MTG off at (0, 0) or on for at least off_window of the duration;
  # the same runs without it end with windows shorter than that (so the reading is what keeps them out).
  def windows(off_window):
    states = []
    config = solve.preset("matlab", method="cmaes", restarts=3, swarm_size=4, max_iterations=2, off_window=off_window)
    solve.optimize(arm, config, penalty=0.3, checkpoint=states.append)
    ends = [x for points in states[-1]["finished"].values() for x, _ in points]
    x = np.asarray(ends) / arm.duration(None)
    n = arm.n_timings // 2
    return x[:, :n], x[:, n:] - x[:, :n]

  _, window = windows(0.0)
  assert np.any(window < 0.5)
  on, window = windows(0.5)
  off = window == 0.0
  assert np.all(on[off] == 0.0) and np.all(window[~off] >= 0.5) and np.any(off)


@pytest.mark.end_to_end
def test_a_pattern_search_from_start_points_starts_at_them_and_resumes(arm):
  # Started from the paper's best known optimum, a random point and a slower optimum, the search's first unit is the
  # three points evaluated, its polish the best one's; a checkpoint's JSON gives the same configuration back.  The
  # best known reads 5.6e-4 N m past a torque limit here (round-off; feasible within the report tolerance): ranked by
  # the strict wall it would come after the 22.94 m/s optimum, and the search would polish that one.
  data = _ROOT / "tests" / "data"
  best, slower = (
    np.asarray(timings.as_array(timings.load(data / f)), float)
    for f in ("optimum_27149.json", "optimum_varus90_22944.json")
  )
  other = np.asarray(arm.definition.duration * np.random.default_rng(0).uniform(size=arm.n_timings))
  states = []
  config = solve.preset("matlab", method="patternsearch", start_points=[best.tolist(), other, slower], budget=200)
  r = solve.optimize(arm, config, checkpoint=states.append)
  assert [s["method"] for s in r.stages][0] == "patternsearch" and r.n_rollouts <= 200 and r.budget_spent
  starts = states[0]["finished"]["start points"]
  assert len(starts) == 3 and np.allclose(starts[0][0], best, atol=1e-7) and starts[0][1] < starts[2][1] < 0
  assert not objective.Problem(arm).eval(best[None]).feasible[0]  # strictly, past its limit
  # The best evaluated: strictly feasible, a neighbour of the start (within 1e-4 m/s of its value as ranked).
  assert r.evaluation.feasible and float(objective.walled_cost(r.evaluation, config.cost)) <= starts[0][1] + 1e-4
  assert solve.checkpoint_config(json.loads(json.dumps(states[-1]))) == config
  # The budget stopped it inside its polish, and it checkpointed there: resumed, it ends where it ended, asking for
  # nothing (it would otherwise run the polish again, to the same end).
  assert states[-1]["stopped"] == "budget" and list(states[-1]["finished"]) == ["start points"]
  calls = []
  again = solve.optimize(arm, resume=json.loads(json.dumps(states[-1])), progress=lambda *a: calls.append(a))
  assert calls == [] and again.budget_spent and again.n_rollouts == r.n_rollouts
  np.testing.assert_array_equal(timings.as_array(again.timings), timings.as_array(r.timings))
  assert [dict(s, wall_time=0) for s in again.stages] == [dict(s, wall_time=0) for s in r.stages]
  # The plan says so: the points first, then the stage from them (the gradient's without its sample).
  assert solve.plan(config, arm.n_timings)[0] == ("3 start point(s)", 3)
  gradient = solve.plan(dataclasses.replace(config, method="gradient", initial_sample=2000), arm.n_timings)
  assert gradient[1][0].startswith("the augmented Lagrangian from 8 start(s)")
  with pytest.raises(ValueError, match="has 14 timings, got 3"):
    solve.optimize(arm, config, start_points=[[0.0, 0.01, 0.02]])
  with pytest.raises(ValueError, match=r"must lie in \[0, 0.06\] s"):
    solve.optimize(arm, config, start_points=[[0.07] * 14])


def test_cmaes_without_its_package_says_which_to_install(arm, monkeypatch):
  monkeypatch.setitem(sys.modules, "cma", None)  # import cma then raises ImportError
  with pytest.raises(ValueError, match="pip install"):
    solve.optimize(arm, solve.preset("matlab", method="cmaes", swarm_size=4, max_iterations=1))


@pytest.mark.end_to_end
@pytest.mark.parametrize(
  "method, settings",
  [
    ("pso", {"swarm_size": 8, "restarts": 2, "initial_sample": 0}),
    ("cmaes", {"swarm_size": 4, "restarts": 2}),
    ("gradient", {"starts": 1, "gradient_iterations": 1, "initial_sample": 8}),
    ("patternsearch", {}),
    ("sample+cmaes", {"swarm_size": 4, "restarts": 2, "initial_sample": 8}),
  ],
)
def test_a_stages_batch_is_the_one_it_evaluates_most(arm, monkeypatch, method, settings):
  # The plan line measures the rollout rate at the first stage's batch: a program the run compiles anyway.
  config = solve.preset("matlab", method=method, max_iterations=2, budget=300, penalty=0.3, **settings)
  sizes = []
  evaluate = objective.Problem.eval

  def recorded(self, x, *args, **kwargs):
    sizes.append(len(x))
    return evaluate(self, x, *args, **kwargs)

  monkeypatch.setattr(objective.Problem, "eval", recorded)
  solve.optimize(arm, config)
  stage = search.STAGES[config.stages[0]]
  assert max(set(sizes), key=sizes.count) == stage.batch(config, arm.n_timings), sizes
