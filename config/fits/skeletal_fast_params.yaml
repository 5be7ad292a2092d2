# issue 24: written from preset("skeletal_fast") = the base of config/fits/skeletal_fast_history.yaml
# with the best values of its tune (xbridge_ros.fitting.curves.tune_history); docs/fitting.md
x_min_nm: -20.0
x_max_nm: 20.0
dx_nm: 0.5
thin_filament_nm: 1120.0
thick_filament_nm: 793.9863413468664
bare_zone_nm: 80.0
overlap_falloff_per_nm: 0.001423604564628924
head_density_per_m2: 4.021614280948126e+16
k_cb_N_per_m: 0.001
x_ps_nm: 7.474689180681633
temperature_K: 288.0
compliance_factor: 0.1000107280738934
max_rate_per_s: 14695.07715
rate_set: thesis
attach_rate_per_s: 77.98794901
attach_width_factor: 33.03192581142947
detach_base_per_s: 41.85681603
detach_offset_per_s: 97.59147865
detach_neg_coeff_per_s_nm3: 0.01184997392
detach_neg_x_nm: -8.500449639093615
detach_pos_coeff_per_s_nm3: 2.449667209
detach_pos_x_nm: 2.1255624160914723
k1_per_s: 200.0
k2_per_s: 3.0
k3_per_s_nm4: 0.01
detach_cliff_x_nm: 10.0
detach_cliff_per_s: 5000.0
off_state: true
k_to_off_per_s: 0.024
k_to_on_per_s: 0.34478054140535747
off_k_force: 0.6256367090530619
off_force_ref_N_per_m2: 162000.0
off_park_fraction: 0.39945083784694246
off_park_x_nm: 0.787761216967928
initial_off_fraction: 0.06507935562039212
titin_k_active_N_per_m2_per_nm: 957.6554523097656
titin_tau_passive_s: 0.01
titin_tau_active_s: 10.0
recommended_dt_s: 0.0001
passive_mode: 'off'
k_passive_N_per_m2_per_nm: 100.0
passive_slack_length_nm: 1050.0
passive_sigma_N_per_m2: 500.0
passive_length_scale_nm: 50.0
passive_offset_N_per_m2: 0.0
min_length_nm: 815.0
force_tolerance_N_per_m2: 1.0e-06
slack_min_bound_fraction: 1.0e-09
slack_only_when_shortened: true
description: 'issue 24: skeletal_fast_2state time-scaled to steady Vmax 10 L0/s, with
  the myosin OFF state (stretch-side parking) and active titin tuned to the history
  goals (config/fits/skeletal_fast_history.yaml); run at dt = 1e-4 s; docs/fitting.md'
