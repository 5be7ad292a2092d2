# Fit spec of the cat_soleus preset (issue 24, docs/fitting.md): the muscle of the published
# experiments of ../shared/BENCHMARKS.md, fitted ONLY on their fit split. Rerun with
#   nice -n 10 xbridge fit config/fits/cat_soleus.yaml --out fit_out --seed 24
# and copy the values of fit_out/cat_soleus_params.yaml into the preset
# (xbridge_ros/core/params.py, _PRESETS["cat_soleus"]).
name: cat_soleus
description: >
  The cat soleus of Kirsch 1994 / Herzog & Leonard 2002 (BENCHMARKS.md): the cycling rates of
  skeletal_fast_2state times 0.342 (= 10 / 13.61, its steady Vmax by one-grid-pass ramps,
  times 0.465: an exact time scaling of the two-state kinetics to the soleus's Vmax of
  4.65 L0/s) as the start, the myosin OFF state and active titin of docs/model.md; the
  cycling rates, the stiffness (compliance_factor), the titin spring and the OFF parking
  fraction fitted to the fit split:
  Kirsch 1994 K and B at 0.8 mm / 35 Hz (four force levels), Herzog & Leonard 2002 at
  9 mm/s, with the DeGroote-Fregly force-velocity (Vmax 4.65 L0/s, steady ramps) and
  force-length curves held. Validation cells are never used here.
base:
  preset: skeletal_fast_2state
  attach_rate_per_s: 36.2644
  detach_base_per_s: 19.4634
  detach_offset_per_s: 45.38
  detach_neg_coeff_per_s_nm3: 0.00551024
  detach_pos_coeff_per_s_nm3: 1.1391
  max_rate_per_s: 6833.21
  recommended_dt_s: 2.0e-4
  off_state: true
  k_to_off_per_s: 0.024
  k_to_on_per_s: 0.39
  off_k_force: 0.5
  off_park_x_nm: 0.75
  initial_off_fraction: 0.0580
  titin_tau_active_s: 10.0
dt_s: 2.0e-4
seed: 24
parameters:
  attach_rate_per_s:              {start: 36.2644, min: 5, max: 2000, log: true}
  detach_base_per_s:              {start: 19.4634, min: 1, max: 1000, log: true}
  detach_offset_per_s:            {start: 45.38,   min: 1, max: 2000, log: true}
  detach_neg_coeff_per_s_nm3:     {start: 0.00551024, min: 1.0e-4, max: 100, log: true}
  compliance_factor:              {start: 0.1,   min: 0.05, max: 0.5, log: true}
  titin_k_active_N_per_m2_per_nm: {start: 300.0, min: 10.0, max: 3000.0, log: true}
  off_park_fraction:              {start: 0.05,  min: 0.001, max: 0.8, log: true}
targets:
  - name: kirsch_fit
    kind: benchmark
    experiment: kirsch1994
    cells: fit
    weight: 2
  - name: herzog_leonard_9mm_per_s
    kind: benchmark
    experiment: herzog_leonard2002
    cells: fit
    weight: 1
  - name: force_velocity
    kind: force_velocity
    source: degroote_fregly
    v_max_L0_per_s: 4.65
    velocities_L0_per_s: [0, 0.5, 1, 1.5, 2, 3, 4]
    settle_s: 3.0
    ramp_nm: 100
    ramp_grid_passes: 1
    max_ramp_s: 0.3
    min_ramp_s: 0.01
    weight: 4
fit:
  global: {enabled: false}
  local: {loss: soft_l1, f_scale: 0.1, max_nfev: 30}
