"""``uavmpc-sweep``: Monte Carlo campaigns of random trials of the Section V scenarios.

A campaign runs ``--trials`` random trials of one scenario kind (``deploy``, ``outgoing``,
``incoming``, ``silent`` or ``lost-link``, or one of the first three at a Crazyflie's
scale) and writes one row per trial to
``DIR/trials.csv`` (or ``.parquet``), then ``DIR/summary.json``, a printed summary and two
figures::

    uavmpc-sweep --scenario outgoing --trials 1000 --agents 5:30 --out DIR

Trial ``k`` has the seed ``--seed + k``, which fixes everything about it: its number of
agents N, uniform in ``--agents A:B`` (the first draw of ``numpy.random.default_rng(seed)``,
:func:`n_agents_of`) and its scenario (:func:`trial_scenario`). The simulation is
deterministic, so a row is reproduced exactly by its seed, whichever machine runs it.

Execution: a local ``concurrent.futures.ProcessPoolExecutor`` with ``--workers`` processes
(default: all cores), or the Dask cluster at ``--scheduler ADDRESS`` (its workers need
``uavmpc`` installed; ``--workers`` is then the cluster's business). Rows are appended as
the trials finish, so an interrupted campaign keeps its finished rows, and rerunning the
same command with the same ``--out`` runs only the seeds that are not in the table yet
(also to extend a campaign with a larger ``--trials``). ``DIR/campaign.json`` records what
the rows depend on: the kind, ``--agents``, ``--duration``, the format, ``--avoidance``,
``--joining``, ``--design``, the realism the trials ran with (every field: ``--realism``'s
table, or else the default ``Realism()``, everything off), the package's version
(``uavmpc_version``) and the design's generated C that the trials load
(``generated_code``: its manifest's ``design_digest`` and
:func:`uavmpc.native.generated_sources_digest`; with ``--scheduler``, this machine's copy,
which the workers are trusted to share). A rerun into the same folder with any of these
different is refused, naming each differing key with its recorded and its new value (of
the realism, the differing fields); so is a folder whose ``campaign.json`` an older
``uavmpc-sweep`` wrote without some of these keys.

A trial that raises (a ``SimulationError``, an impossible placement, ...) gives a row with
its seed, its ``error`` message and missing values (NaN / NA) for the measurements; a trial
whose worker process dies (a crash in C) is rerun alone and recorded with an ``error`` if it
kills its process again. Nothing is lost.

Exit codes: 0 the campaign ran (whatever its success rate: failures are data), 2 a usage
error (one line ``uavmpc-sweep: error: ...`` on stderr), 130 interrupted (the finished rows
are kept; rerun to resume).

Documented choices of the random trials
---------------------------------------
* W is the paper's 20 m square (``Workspace.square(20.0)``). The formation agents start
  hovering at rest uniformly in W, at least ``MARGIN`` = 1 m from its border and
  ``MIN_SEPARATION`` = 2 m apart (:func:`uavmpc.scenarios.random_positions`, the built-ins'
  values). 30 agents fit easily: an 18 m x 18 m square holds ~56 random 2 m-apart points
  at jamming; ``random_positions`` placed 30, 40 and 50 agents for each of seeds 0-49 in at
  most 5 ms. ``MAX_AGENTS`` = 50 is the largest N accepted.
* ``outgoing``: one random agent; a random rotor keeps a uniform effectiveness in
  [0.4, 0.8] (a 20-60 % loss; the paper's is 40 %) from a uniform time in [15, 25] s (the
  paper's is 20 s); it leaves towards a random side of W, ``(+-40, y(t_fault))`` or
  ``(x(t_fault), +-40)`` (the paper's ``(40, y(20 s))`` on any of the four sides).
* ``silent``: one random agent falls silent and drops out at a uniform time in [15, 25] s
  (``FaultSpec.silent``); ``lost-link``: one random agent's link is down from a uniform
  time in [15, 25] s for a uniform 1-10 s (``LINK_DOWN``: from shorter than the 2 s
  neighbour timeout to five times it). Both last as long as ``outgoing``.
* ``incoming``: N counts the formation and 1-3 joining agents (at most N - 1). These start
  at rest beyond one random side of W, 5-15 m outside it, at lateral coordinates uniform in
  [-9, 9] m (so that the closest point of W lies on that side, 1 m from its corners) and at
  least 2 m apart laterally (so that their straight paths to W keep 2 m apart too); each
  appears at a uniform time in [0, 10] s, the later ones farther out (so that none appears
  in the path of one already flying).
* ``crazyflie-deploy``, ``crazyflie-incoming``, ``crazyflie-outgoing``: the trial of the
  paper's kind at a Crazyflie's scale, as the ``crazyflie-*`` built-ins
  (``uavmpc.scenarios.builtins.lab_scale``): every length x 0.2 (W a 4 m square, agents
  0.4 m apart, joining agents 1-3 m outside), the safety distance 0.3 m, the events at
  half the time (a fault at 7.5-12.5 s), 3/4 of the duration, the faulty rotor at 0.8
  (a PD attitude loop holds no larger loss within the tilt bound), the working regions
  when an agent leaves, and the setpoint design on the Crazyflie: ``--design``,
  ``--avoidance``, ``--joining`` and ``--airframe`` default to the kind's own.
* The draws: ``numpy.random.SeedSequence(seed)`` spawns two child seeds, one for the
  positions of the formation (``random_positions``), one for the events above, so that the
  first agents of a seed sit at the same places whatever N is.
"""

from uavmpc.sweep.cli import main

__all__ = ["main"]
