# A short demonstration (4.2 s): activation rise, isometric hold, a stretch, and a fast
# release that drops the half-sarcomere slack, then recovery of force.
name: demo_rest
title: "Demo: activation rise, isometric hold, stretch, fast release to slack, recovery"
description: >
  From rest at L0, activation ramps from 0 to 1 in 0.2 s; the force rises to its isometric
  value (1.62e5 N m^-2) during a 1 s hold; a 0.5 s stretch at 200 nm/s (to 1260 nm) shows
  the short-range-stiffness peak; after a 0.5 s hold a release of 20 nm in 4 ms (5000
  nm/s, far faster than the bridges can follow) drops the force to zero: the
  half-sarcomere is slack, shortening unloaded ahead of the command, for about 0.8 s until
  the bridges take up the slack; it then redevelops force at 1240 nm, and activation
  falls back to 0 at the end.
dt_s: 0.001
params: {preset: thesis}
vars:
  L0: 1160
initial_length_nm: L0
segments:
  - {name: activate, duration_s: 0.2, f_act: 0.0, f_act_end: 1.0, hold: true}
  - {name: isometric, duration_s: 1.0, hold: true}
  - {name: stretch, duration_s: 0.5, velocity_nm_per_s: 200}
  - {name: hold_long, duration_s: 0.5, hold: true}
  - {name: release, duration_s: 0.004, velocity_nm_per_s: -5000}
  - {name: recover, duration_s: 1.5, hold: true}
  - {name: relax, duration_s: 0.5, f_act: 1.0, f_act_end: 0.0, hold: true}
  - {name: rest, duration_s: 3.0, f_act: 0.0, hold: true}
t0_segment: activate
readout:
  - {name: force_isometric, quantity: force, segment: isometric, at: end,
     description: "isometric force at L0 (N m^-2)"}
  - {name: force_peak_stretch, quantity: force, segment: stretch, reduce: max,
     description: "largest force during the stretch (N m^-2)"}
  - {name: slack_in_release, quantity: slack, segment: release, reduce: max,
     description: "1 if the release made the half-sarcomere slack"}
  - {name: force_recovered, quantity: force, segment: recover, at: end,
     description: "force redeveloped at the end of the recovery hold (N m^-2)"}
