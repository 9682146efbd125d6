# Scenario 3 of Zhang et al., "A Novel Real-Time Penetration Path Planning Algorithm for
# Stealth UAV in 3D Complex Dynamic Environment": Paper Table 8: thirteen radars, three pop-ups.
# Positions from the paper; radar constants, RCS and pop-up triggers are our choices,
# explained in docs/models.md (the paper does not give them). Units are in the field names;
# c2 is in m^-2 (eq. 7 with R in metres and sigma in m^2).
name: scenario3
description: "Paper Table 8: thirteen radars, three pop-ups"
origin: {lat_deg: -35.3632621, lon_deg: 149.1652374, alt_m: 584.0}
region: {x_km: [0, 25], y_km: [0, 25], z_km: [0, 3]}
start: {x_km: 5, y_km: 5, z_km: 2}
goal: {x_km: 25, y_km: 25, z_km: 2, radius_km: 0.5}
vehicle:
  speed_km_h: 500
  max_heading_change_deg: 60
  max_pitch_deg: 60
  max_roll_deg: 45
rcs: {model: ellipsoid, a_m: 0.3172, b_m: 0.1784, c_m: 1.003}
detection:
  scans: 3
  fusion: {k0: auto, k0_factor: 1.5, k0_rounding: ceil}
# One radar type everywhere: P_t = 0.5 at 12 km against a 1 m^2 target (c2 = 1 / 12000^4).
templates:  # anchors reused below; the loader ignores this block
  radar: &radar {c1: 2.0, c2: 4.8225e-17}
threats:
  - {id: T1, x_km: 5, y_km: 10, z_km: 0, <<: *radar}
  - {id: T2, x_km: 10, y_km: 20, z_km: 0, <<: *radar}
  - {id: T3, x_km: 5, y_km: 20, z_km: 0, <<: *radar}
  - {id: T4, x_km: 10, y_km: 5, z_km: 0, <<: *radar}
  - {id: T5, x_km: 15, y_km: 10, z_km: 0, <<: *radar}
  - {id: T6, x_km: 15, y_km: 15, z_km: 0, <<: *radar}
  - {id: T7, x_km: 20, y_km: 15, z_km: 0, <<: *radar}
  - {id: T8, x_km: 10, y_km: 15, z_km: 0, <<: *radar}
  - {id: T9, x_km: 22, y_km: 20, z_km: 0, <<: *radar}
  - {id: T10, x_km: 15, y_km: 21, z_km: 0, <<: *radar}
  - {id: T11, x_km: 5, y_km: 15, z_km: 0, <<: *radar, kind: popup,
     trigger: {at_time_s: 30}}
  - {id: T12, x_km: 10, y_km: 10, z_km: 0, <<: *radar, kind: popup,
     trigger: {at_time_s: 60}}
  - {id: T13, x_km: 20, y_km: 10, z_km: 0, <<: *radar, kind: popup,
     trigger: {at_time_s: 90}}
