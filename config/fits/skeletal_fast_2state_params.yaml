# issue 15's skeletal_fast, renamed skeletal_fast_2state in issue 24 (values unchanged)
# fitted by xbridge fit (skeletal_fast, config/fits/skeletal_fast.yaml), seed 15, cost 0.00420339, NOT CONVERGED
# command: xbridge fit config/fits/skeletal_fast.yaml --out /tmp/fitx/preset2 --seed 15 --local-cluster 2
params:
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
  max_rate_per_s: 20000.0
  rate_set: thesis
  attach_rate_per_s: 106.1415985968332
  attach_width_factor: 33.03192581142947
  detach_base_per_s: 56.96712661805419
  detach_offset_per_s: 132.8220024469833
  detach_neg_coeff_per_s_nm3: 0.01612781450708823
  detach_neg_x_nm: -8.500449639093615
  detach_pos_coeff_per_s_nm3: 3.3339970720688075
  detach_pos_x_nm: 2.1255624160914723
  k1_per_s: 200.0
  k2_per_s: 3.0
  k3_per_s_nm4: 0.01
  recommended_dt_s: 0.0001
  passive_mode: 'off'
  k_passive_N_per_m2_per_nm: 100.0
  passive_slack_length_nm: 1050.0
  passive_sigma_N_per_m2: 500.0
  passive_length_scale_nm: 50.0
  passive_offset_N_per_m2: 0.0
  min_length_nm: 815.0
  description: fitted by xbridge fit (skeletal_fast, config/fits/skeletal_fast.yaml),
    seed 15, cost 0.00420339, NOT CONVERGED
