"""A search is a sequence of stages, each a unit of a run: ``Config.method`` names them, joined by ``+``.

Every stage is a module here behind one small interface:

* ``plan(config, dim, first)``: its line of the run's plan and the most
  rollouts it can take (``first``: whether it is the run's first stage);
* ``batch(config, dim)``: the size of the batch it evaluates most often, a
  program the run compiles (the plan line measures its rollout rate there);
* ``run(run, key, starts)``: a generator that asks the run (``run.Run``) for
  every evaluation it needs and returns the points it ended at, the best
  first; ``starts`` are the points the stage before it ended at (None for the
  first), from which it picks its own.

A stage is added by writing its module and a line of ``STAGES``; the drivers
(``pitchjax.solve.optimize``, ``solve.SideBySide``) run any sequence of them.
"""

from pitchjax.search import cmaes, gradient, pattern, sample, swarm

STAGES = {"sample": sample, "pso": swarm, "cmaes": cmaes, "patternsearch": pattern, "gradient": gradient}
