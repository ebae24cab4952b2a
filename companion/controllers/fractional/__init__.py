"""Seed 001: fractional-order PI^λ-D control of the Parrot minidrone (the computational core).

:mod:`.operator` (s^α, Oustaloup and Grünwald–Letnikov), :mod:`.validation` (against the closed forms),
:mod:`.pild` (PI^λ-D and the integer PD/PID baselines, eq. 16–20), :mod:`.config` (pild.toml),
:mod:`.plant_model` (the second-order-integrator loops of eq. 32 and their closed-loop step),
:mod:`.stability` (RRB/CRB/IRB, eq. 21–29; its PNGs are drawn by :mod:`companion.reports.plots`), :mod:`.ga` (DEAP),
:mod:`.tuning` (GA on ITAE, eq. 30–31; ``main(argv)`` for ``companion tune pild``),
:mod:`.tuning_report`; the benchmark is :mod:`companion.benches.pild`. The flown controller: :mod:`.position`
(the x, y, z loops as the companion controller ``pild``; :mod:`.position_config` writes tuned gains for it); the
operator and the PI^λ-D law themselves live in :mod:`mavlink_bridge.fractional`, shared with the onboard attitude
loop (plant_sitl SIM_INNER_LOOP 4); the paper's scenarios are :mod:`companion.experiments.pild_001`.

The paper's inconsistencies, each recorded [reading] where it is used, with what was chosen:

* ψ/τ_z = 12320 in eq. 32, but 1/I_z = 7353 (Table 6, 1.36e-4) or 7321 (the airframe, 1.366e-4):
  tuning uses eq. 32 as printed (``paper_loops``), ``airframe_loops`` uses 1/I_z.
* T_dfx = T_dfy = 1.6989 (eq. 33, Table 1 1.699) is not 1/(θ_t k) = 2.004 for k = 9.98; T_dfz = 1.39 is.
  The attitude bounds 0.0017 / 0.0023 / 0.0034 are not 1/(θ_t k) = 0.0069 / 0.0092 / 0.0081 either.
  Table 1's printed bounds are the GA box.
* Eq. 22 sets |Im| = √3 |Re| and eq. 23 turns it into the range 0 < T_df < 1/(θ_t k); our derivation of
  eq. 21 has Im = √(4θ_t k T_df − 1)/(2θ_t) (eq. 21 prints √(1 − 4θ_t k T_df)), same bound.
* Eq. 29 prints ε² − σ² for |(jω)^λ|² = ε² + σ² and swaps the ω powers of the T_df and θ_t terms;
  eq. 34 agrees with the corrected form, eq. 35 drops the (ε² + σ²) factor on its θ term.
* Table 1's K_p column is lost in the text: K_p's bound is the CRB intercept T_df/θ_t. Its K_i bounds
  are not the CRB's maxima (x: 57.5 at λ = 0.5); used as printed.
* Eq. 8 has ẍ = −gθ, eq. 14 ẍ = +(f_t/m)θ: positive loop gains here. Table 6 prints g = 9.98 "m²".
* η (eq. 18) is never given: 0.01. The integer PD/PID structure is never given: derivative on the
  error (the ``_y`` kinds put it on the measurement, as PI^λ-D does).
* Eq. 38's intervals are written 0 ≥ t > 5 etc. (reversed inequalities); Table 4's PI^λ-D rotor
  "control signal measures" (7.47) and the PID/PD ones (~3e4) differ by four orders of magnitude,
  and Table 5's ψ ITAE of 1e-11 is far below any step's — the scenarios will need their own reading.
"""
