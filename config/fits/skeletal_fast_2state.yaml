# Fit spec of the two-state skeletal_fast_2state preset (issue 15; it was named
# skeletal_fast until issue 24 refitted that name; docs/fitting.md). Rerun with
#   nice -n 5 xbridge fit config/fits/skeletal_fast_2state.yaml --out fit_out --seed 15 --local-cluster 2
# and copy the values of fit_out/skeletal_fast_2state_params.yaml into the preset
# (xbridge_ros/core/params.py, _PRESETS["skeletal_fast_2state"]).
# Its force-velocity target reads 100 nm ramps: at compliance_factor 0.1 a transient
# (issue 24); kept as it was so that the fit reproduces the shipped set.
name: skeletal_fast_2state
description: >
  A fast skeletal half-sarcomere: the two-state model with the thesis rate shapes (Gaussian
  attachment, piecewise cubic detachment) and every rate constant, the power stroke, the
  head density, the strain per length change (compliance_factor) and the thick filament /
  ascending-limb overlap freed, fitted to the
  DeGroote-Fregly 2016 curves of core/hill.py: steady-state force-velocity over 0..Vmax
  (Vmax = 10 L0/s, L0 = 1160 nm) by long ramps, active force-length by isometric holds,
  and an isometric stress of 1.62e5 N m^-2 at L0 (the thesis preset's), at the preset's
  time step dt = 0.1 ms, with the force-velocity results required to agree with
  dt = 10 us (dt_check).
base:
  preset: thesis
  max_rate_per_s: 20000
  recommended_dt_s: 1.0e-4     # not used by the equations: tells muscle_node the step
dt_s: 1.0e-4
seed: 15
parameters:
  attach_rate_per_s:          {start: 145.7,   min: 20,     max: 20000, log: true}
  attach_width_factor:        {start: 0.7473,  min: 0.05,   max: 50,    log: true}
  detach_base_per_s:          {start: 94.47,   min: 1,      max: 2000,  log: true}
  detach_offset_per_s:        {start: 0.0,     min: 0,      max: 1000}
  detach_neg_coeff_per_s_nm3: {start: 0.175,   min: 0.001,  max: 10000, log: true}
  detach_neg_x_nm:            {start: -5.361,  min: -15,    max: 0}
  detach_pos_coeff_per_s_nm3: {start: 0.1456,  min: 0.001,  max: 1000,  log: true}
  detach_pos_x_nm:            {start: -2.295,  min: -15,    max: 10}
  x_ps_nm:                    {start: 7.983,   min: 2.5,    max: 12}
  compliance_factor:          {start: 0.18,    min: 0.1,    max: 0.5}
  head_density_per_m2:        {start: 2.399e+16, min: 5.0e+15, max: 2.0e+17, log: true}
  thick_filament_nm:          {start: 799.2,   min: 700,    max: 950}
  overlap_falloff_per_nm:     {start: 0.0009463, min: 0.0005, max: 0.005, log: true}
targets:
  - name: force_velocity
    kind: force_velocity
    source: degroote_fregly
    v_max_L0_per_s: 10
    velocities_L0_per_s: [0, 0.5, 1, 1.5, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    settle_s: 0.1
    ramp_nm: 100
    max_ramp_s: 0.1
    min_ramp_s: 0.01
    weight: 2
  - name: force_length
    kind: force_length
    source: degroote_fregly
    lengths_nm: [700, 800, 900, 1000, 1080, 1160, 1250, 1350, 1450, 1550, 1650, 1750]
    settle_s: 0.15
    weight: 1
  - name: isometric_stress
    kind: force_length
    source: degroote_fregly
    normalize: none
    sigma_max_N_per_m2: 1.62e5
    lengths_nm: [1140, 1160, 1180]
    settle_s: 0.15
    weight: 0.5
dt_check:
  dt_s: 1.0e-5
  tolerance: 0.015
  weight: 1
  targets: [force_velocity]
fit:
  global: {popsize: 6, maxiter: 60, tol: 0.01, chunk_size: 39}
  local: {loss: soft_l1, f_scale: 0.1, max_nfev: 40}
