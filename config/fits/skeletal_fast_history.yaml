# Tune spec of the skeletal_fast preset of issue 24 (docs/fitting.md, docs/model.md). Rerun with
#   nice -n 10 python -m xbridge_ros.fitting.curves config/fits/skeletal_fast_history.yaml --tune --out tune_out
# (a bounded Nelder-Mead search of xbridge_ros.fitting.curves.tune_history, about 10 s per
# evaluation on the loaded 2-core machine) and copy the values of
# tune_out/skeletal_fast_params.yaml into the preset (core/params.py, _PRESETS["skeletal_fast"]).
# The base is skeletal_fast_2state with every cycling rate (and the rate cap) times
# 10 / 13.61, its steady Vmax read by ramps of one grid pass: an exact time scaling of the
# two-state kinetics to Vmax 10 L0/s (force-velocity shape, force-length and the isometric
# stress unchanged); then the myosin OFF state (k_to_off fixed at MODEL_SPEC's prototype
# value) and active titin. The force-depression goal is not counted: none of these
# extensions makes a depression (docs/fitting.md).
name: skeletal_fast
base:
  preset: skeletal_fast_2state
  attach_rate_per_s: 77.98794901
  detach_base_per_s: 41.85681603
  detach_offset_per_s: 97.59147865
  detach_neg_coeff_per_s_nm3: 0.01184997392
  detach_pos_coeff_per_s_nm3: 2.449667209
  max_rate_per_s: 14695.07715
  off_state: true
  k_to_off_per_s: 0.024
  titin_tau_active_s: 10.0
dt_s: 1.0e-4
free:   # name: {start, min, max}, searched in log10
  k_to_on_per_s:                  {start: 0.3917, min: 0.05, max: 5.0}
  off_k_force:                    {start: 0.5068, min: 0.01, max: 20.0}
  off_park_fraction:              {start: 0.4956, min: 0.01, max: 1.0}
  off_park_x_nm:                  {start: 0.75,   min: 0.3,  max: 5.0}
  titin_k_active_N_per_m2_per_nm: {start: 700.0,  min: 50.0, max: 5000.0}
ignore: [force_depression_fraction_F0]
max_evaluations: 60
