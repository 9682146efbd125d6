# Example configuration of the stealth-onboard replanning daemon. Every field is documented in
# docs/configuration.md (type, default, meaning); fields left out take their defaults, unknown
# fields are errors. Relative paths are resolved against this file's folder.
# Frame: local ENU km (x east, y north, z up) at `origin`; the region and goal of scenario 1
# (missions/scenario1.yaml) around ArduPilot's SITL default location.

link:
  url: "udpin:127.0.0.1:14551"       # pymavlink-style: udpin/udpout/tcp/tcpin HOST:PORT, /dev/...
  sysid: 1                           # ours: a companion computer shares the autopilot's sysid
  compid: 195                        # MAV_COMP_ID_PATHPLANNER (default)
  vehicle_sysid: 1
  vehicle_compid: 1                  # the autopilot
  # signing:                         # optional MAVLink 2 signing (docs/protocol.md#signing)
  #   key_file: /etc/stealth-onboard/mavlink.key
  #   link_id: 1

cycle:
  rate_hz: 1.0                       # replanning cycles per second
  budget_ms: 200                     # planning time per cycle (must be below the period)
  deadline_fraction: 0.7             # the planner stops at 70 % of it (room for its last step)

planner:
  name: improved-astar               # improved-astar | improved-astar-paper | sas | dstar
  options: {}                        # the planner's options by name, e.g. {horizon: 3}
  weights:                           # eq. 18 cost weights (docs/planners.md), e.g. peak: 400
    p_limit: 0.4                     # P_c: the soft limit; decision.unsafe_p_net follows it
    peak_rate: 20                    # km of path one unit of peak P_net is worth: the planner's
    #                                  choice, the refinement and the decision's "no worse"
  refine:                            # route refinement of each complete plan (planning/refine.py)
    enabled: true
    plan_share: 0.75                 # the search gets 75 % of the planner's deadline
  isolation: process                 # the planner in a child process (thread: in the daemon's)
  process_timeout_s: 5               # no answer within max(3 x budget, 5 s): process replaced
  start_timeout_s: 120               # the planner process's start (kernel compilation)

vehicle:
  speed_km_h: 500                    # expected; the autopilot's cruise speed is planned with
  speed_tolerance_pct: 10            # a bigger difference from it is reported (STATUSTEXT)
  max_heading_change_deg: 60         # phi_max, eq. 3
  max_pitch_deg: 60                  # beta_max, eq. 4
  max_roll_deg: 45                   # theta_max, eq. 5

region: {x_km: [0, 25], y_km: [0, 25], z_km: [0, 3]}
origin: {lat_deg: -35.3632621, lon_deg: 149.1652374, alt_m: 584.0}   # leave out: vehicle home
goal: {x_km: 25, y_km: 25, z_km: 2, radius_km: 0.5}                  # leave out: no goal yet

rcs: {model: ellipsoid, a_m: 0.3172, b_m: 0.1784, c_m: 1.003}
detection:
  scans: 3
  fusion: {k0: auto, k0_factor: 1.5, k0_rounding: ceil}

# threats_file: known_threats.yaml   # optional: known radars, scenario format (`threats:` list)

reports:                             # a THREAT_REPORT outside these is rejected and counted
  max_distance_km: 300               # straight-line distance of the radar from the origin
  alt_m: [-500.0, 10000.0]           # radar altitude AMSL
  c1: [0.01, 20.0]
  c2_per_m2: [1.0e-26, 1.0e-9]       # write 1.0e-9, not 1e-9 (YAML 1.1 reads that as text)
  max_threats: 100
  seq_scope: threat                  # threat: seq per (sender, threat_id); sender: per sender

bank_limit:
  policy: report                     # report a mismatch (STATUSTEXT) | set the autopilot's
  param: ROLL_LIMIT_DEG              # LIM_ROLL_CD on older ArduPilot Plane, FW_R_LIM on PX4

decision:
  # unsafe_p_net: 0.4                # replace the flown mission when its peak P_net is above
  #                                    (default: planner.weights.p_limit)
  unsafe_min_gain: 0.02              # ... by a candidate at least 0.02 lower
  min_peak_gain: 0.1                 # ... or when a candidate's peak is 0.1 lower
  min_improvement: 0.1               # ... or it costs 10 % less at no higher peak
  hold_slack_p_net: 0.15             # same picture: unsafe only if the peak grew by this
  on_route_km: 0.3                   # judge the flown mission from the vehicle's foot point on its leg
  adopt_new_picture: true            # a new threat picture: fly its route if no worse
  #                                    (cost + planner.weights.peak_rate x peak P_net)
  answer_new_threats: true           # a pop-up off the route: upload the route chosen for it once
  wait_for_search: true              # an unsafe answer to an unfinished search waits one call
  settle_s: 20                       # after a swap, judge it by its accepted figures until joined

logs:
  tlog: null                         # e.g. /var/log/stealth-onboard/link.tlog
  missions_dir: null                 # e.g. /var/lib/stealth-onboard/missions

statustext:
  min_interval_s: 1.0                # at most one STATUSTEXT a second
  repeat_interval_s: 10.0            # the same text at most every 10 s
