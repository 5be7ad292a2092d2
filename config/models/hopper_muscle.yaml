# The hopper's muscle (docs/hopping.md): the one place where its parameters are defined.
# Read by xbridge_ros.body.muscles.load_hopper_muscle() and, as params_file, by muscle_node
# (which reads the 'params' key: HalfSarcomereParams fields, may name a preset).
#
# PROVISIONAL: a fast gaussian_quartic parameter set chosen for this hopper (not fitted to
# any data) until the fitted preset 'skeletal_fast' of issue 15 lands; then 'params' becomes
# {preset: skeletal_fast}. At dt_s = 0.1 ms: isometric stress 6.9e4 N m^-2 at activation 1,
# maximum shortening velocity about 2.5 L0/s; attachment at k1 = 2000 s^-1 needs dt <= ~0.13 ms.
params:
  preset: gaussian_quartic
  k1_per_s: 2000.0
  k2_per_s: 300.0
  k3_per_s_nm4: 20.0
  description: "PROVISIONAL hopper muscle (xbridge_ros config/models/hopper_muscle.yaml): gaussian_quartic, k1 2000 s^-1, k2 300 s^-1, k3 20 s^-1 nm^-4; not fitted"
muscle:
  dt_s: 0.0001                         # model step, s (substeps of one loop step)
  n_half_sarcomeres_in_series: 100000.0  # fibre length at L0 = 1e5 x 1160 nm = 0.116 m
  cross_section_area_m2: 0.006         # force N = stress x area (about 410 N isometric)
  spindle_settle_s: 3.0                # isometric settling of the spindle at start, s
