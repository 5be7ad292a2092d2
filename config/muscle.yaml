# Parameters of muscle_node (docs/muscle_node.md). Use with
#   muscle_node --ros-args --params-file config/muscle.yaml
# ("/**" applies them to the node under any name or namespace).
# Write floating-point values with a decimal point: 1160.0, not 1160.
/**:
  ros__parameters:
    muscles: []                 # names of several muscles (their parameters as <name>.<p>); [] = one (read-only)
    per_muscle_topics: true     # with muscles: the std_msgs topics of each muscle too (read-only)
    dt_s: 0.0                   # model time step, s; 0 = the preset's recommended_dt_s, else 0.001 (read-only)
    publish_rate_hz: 1000.0     # tick rate on the node clock, Hz (runtime-changeable)
    preset: thesis              # thesis | thesis_passive | gaussian_quartic | skeletal_fast (read-only)
    params_file: ""             # YAML model parameters; "" = use preset (read-only)
    initial_length_nm: 1160.0   # length and length command at start and after ~/reset, nm
    initial_activation: 0.0     # activation at start and after ~/reset, 0..1
    cross_section_area_m2: 0.0  # 0 = force topic as stress N m^-2; > 0 = in N (muscle_states effort: N always)
    qos_depth: 10               # KEEP_LAST depth of the output topics (read-only)
    qos_command_depth: 1000     # KEEP_LAST depth of the command subscriptions; lost ones are counted (read-only)
    qos_reliability: reliable   # reliable | best_effort (read-only)
    qos_command_reliability: reliable  # of the command subscriptions; best-effort publishers get a twin (read-only)
    timed_command_interpolation: hold  # muscle_commands (stamped): hold | linear (read-only)
    timed_command_max_lead_s: 60.0     # latest accepted stamp ahead of the model, s (read-only)
    max_catchup_steps: 1000     # most steps one tick may run; beyond: skipped and warned
    length_cmd_min_nm: 500.0    # accepted length command range, nm
    length_cmd_max_nm: 2500.0
    record_path: ""             # recording output; "" = off (read-only)
    executor: auto              # events (wall clock) / single_threaded (sim time) | single_threaded | events (read-only)
    tick_source: auto           # thread (own wall-clock thread, least CPU) | timer (rclpy timer) | auto (read-only)
    tick_thread_priority: 0     # 1..99: SCHED_FIFO tick thread (needs CAP_SYS_NICE or rtprio); 0 normal (read-only)
    step_mode: tick             # tick (ticks at publish_rate_hz) | cosim (stamped requests run the steps; docs/cosim.md) (read-only)
    use_sim_time: false         # true: model time follows /clock
    sim_time_anchor_s: 0.0      # under sim time: /clock time the schedule is anchored at; 0 = the first /clock (read-only)
    # ---- modes (docs/muscle_node.md "Modes"; all read-only)
    mode: length                # length (length_cmd, nm) | mtu (mtu_length_cmd, m) | force (force_cmd)
    activation_input: direct    # direct (activation, 0..1) | calcium (calcium, mol/L)
    initial_calcium_M: 0.0      # calcium at start and after ~/reset, mol/L
    calcium_k_on_per_M_per_s: 1000000.0  # thin-filament on-rate, M^-1 s^-1
    calcium_k_off_per_s: 20.0   # thin-filament off-rate, s^-1
    n_half_sarcomeres_in_series: 1.0  # fibre length = n * hs_length (mtu: e.g. 5000.0)
    # mtu mode: needs cross_section_area_m2 > 0; force_cmd (force mode) is in the unit of
    # the published force (N with an area, else N m^-2)
    tendon_model: degroote2016  # degroote2016 | linear | none (rigid)
    tendon_slack_length_m: 0.001
    tendon_stiffness_N_per_m: 0.0      # linear only; 0 = max force / (strain * slack length)
    tendon_max_isometric_force_N: 0.0  # 0 = 1.62e5 N m^-2 * cross_section_area_m2
    tendon_strain_at_max_isometric_force: 0.049
    mtu_length_cmd_min_m: 0.0   # accepted mtu_length_cmd: (min, max], m
    mtu_length_cmd_max_m: 1.0
    # spindle: gamma_dynamic, gamma_static in (0..1); spindle/ia_rate, spindle/ii_rate out
    spindle_enabled: false
    spindle_settle_s: 3.0       # isometric settling at start and on ~/reset, s
    spindle_params_file: ""     # SpindleParams fields (YAML/JSON); overrides the gains below
    spindle_baseline_activation_bag: 0.3
    spindle_baseline_activation_chain: 0.3
    spindle_k_dynamic_bag_spikes_per_s_per_N_per_m2: 0.001
    spindle_k_yank_bag_spikes_per_s_per_N_per_m2_per_s: 0.00015
    spindle_k_static_chain_spikes_per_s_per_N_per_m2: 0.001
    spindle_ii_k_chain_spikes_per_s_per_N_per_m2: 0.0008
    spindle_ia_threshold_spikes_per_s: 5.0
    spindle_ii_threshold_spikes_per_s: 5.0
