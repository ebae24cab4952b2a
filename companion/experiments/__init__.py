"""Paper experiments: one shared layer, one subfolder per seed paper.

The shared layer:

* :mod:`~companion.experiments.scenario_config` — the one scenario loader (``configs/scenarios/*.toml``: a mission
  flown by several controllers, the paper's numbers, the goals); a paper's own tables extend it (for example the
  ``[lbmpc]`` table of :mod:`~companion.experiments.lbmpc_002.bench_lbmpc_scenario`) and validate with the same
  helpers (:mod:`~companion.experiments.validate`), so every mistake names the file and the key.
* :mod:`~companion.experiments.statistics` — mean ± 95 % confidence interval over seeds and the paired test that
  decides whether an ordering may be stated; the Wilson interval of a success rate (a catch rate).
* :mod:`~companion.experiments.runner` — many independent flights (plant-sitl in lockstep over UDP, each bench's
  ``fly_run``), ``--jobs`` at a time in worker processes (default one per core) or on a Dask cluster
  (``--scheduler``: :mod:`~companion.experiments.dask_campaign`, each flight in a forked child of its worker,
  :mod:`~companion.experiments.forked_call`), one progress line, results in task order; the options are checked by
  :mod:`~companion.experiments.campaign_options`, and :mod:`~companion.experiments.digest` hashes a campaign's
  results without the timings, so two executors can be compared.
* :mod:`~companion.experiments.tuning` — rule 2's gain tuner: one seeded, budgeted search (log10 box coding, the
  hand gains as candidate 0, a Latin hypercube, local refinement) for every controller of a table, on training seeds;
  :mod:`~companion.experiments.tuning_config` (the ``[scenario.tuning]`` table: free gains, boxes, budget, training
  seeds; the tuned record ``configs/tuning/<name>.json`` the benches read; the held-out seed check) and
  :mod:`~companion.experiments.tuning_run` (flying the rounds through the runner, writing the record).
* :mod:`~companion.experiments.report` — ``results.json`` (strict JSON) and the table of every bench's run folder.
* :mod:`~companion.experiments.readme_block` — a README block between two marker lines, written from a bench's
  committed result files or checked against them (rule 6).
* Metrics: :mod:`companion.reports.metrics` (tracking RMSE, overshoot, settling) plus each paper's own
  (``bench_tube_metrics.py``, ``bench_lbmpc_metrics.py``).

One subfolder per seed paper: :mod:`~companion.experiments.lbmpc_002` (Bouffard, Aswani, Tomlin, LBMPC on a
quadrotor: ground effect, step response, mis-learning, ball catching) and :mod:`~companion.experiments.tube_mpc_003`
(Tube-MPC + CFO-MCC: the simulation table with its step scenario, the wind sweep, the real-flight table, the wind
bound, the README tables; lab notes in ``tube_mpc_003/NOTES.md``). A new paper is
one more folder here, one inner-loop module in plant_sitl, one controller module and its configs.

Rules for every paper benchmark (issue 13; a bench that breaks one says so in its table):

1. **Fair baselines.** Every controller in one table flies with the same limits (tilt, thrust, input rate / jerk),
   the same sensors and the same disturbance draws (the same seeds). A baseline gets either the shared estimator
   configured to match its own model, or none; never an estimator set up for another controller's model.
2. **Same tuning effort.** Each controller's free gains are tuned by the same procedure and budget on training
   seeds; the table is flown on held-out seeds. Each gain says whether it came from the paper or from tuning.
3. **Claims need statistics.** Report mean ± 95 % confidence interval over ≥ 20 seeds; state an ordering
   ("A < B") only when a paired test over the same seeds separates them (p < 0.05), else the table says "tie".
4. **Metrics as the paper defines them**, and ours beside them under a different name. Overshoot and settling
   time are computed on a step where the paper had a step; peak excursion is reported next to any averaged metric.
5. **Every scenario value is labelled** ``[paper]`` (stated in the paper), ``[reading]`` (the paper is ambiguous;
   say how it was read) or ``[chosen]`` (not in the paper; say why). No "physically impossible" claim for a number
   that a ``[chosen]`` value made impossible.
6. **README figures come from result files.** Each bench writes its JSON / Markdown into the run folder; the
   README's tables are produced from them, and a test fails when the README disagrees with the committed results.
"""
