# The mission executive's settings (runtime/mission/config.py documents every key).
type: mission
model: models/ce_planner.onnx     # ONNX ranker: the CE model trained on planner labels
top_k: 60                          # ranked pairs searched by the planner past its prefilters, best first, before
                                   # giving up (pairs the start checks or prefilters prove infeasible do not count);
                                   # 20 decided 58 of the 181 bench situations, 60 decides 84 (docs/benchmarks.md)
max_screened: 2000                 # ranked pairs looked at, at most (400 cut 54 of the searches short of 60)
per_grasp_pair: 2                  # ranked pairs on the same two grasp points before every other two had a turn
fast_first: true                   # the top pairs first by the fast judge, the full planner only where it cannot tell
rate: 50.0                         # [Hz] setpoints to every driver
usage: 0.9                         # share of each velocity / acceleration / jerk limit the timed motions use
approach: {max_speed: 0.4, max_accel: 0.5, max_jerk: 2.0}     # one base to its grasp position [m/s, m/s^2, m/s^3]
transport: {max_speed: 0.25, max_accel: 0.25, max_jerk: 1.0}  # both bases carrying the object
arm: {pre_grasp: 0.08, lift: 0.08, max_speed: 0.2, max_accel: 0.4, max_jerk: 2.0, close_time: 1.0}
supervisor: {mocap_timeout: 0.1, base_tracking: 0.15, object_tracking: 0.2, check_rate: 100.0}
retreat: 0.5                       # [m] each base backs away from the placed object
timeouts: {wait_for_system: 20.0, decide: 120.0, approach: 60.0, reach: 30.0, grasp: 10.0, lift: 15.0,
           transport: 180.0, place: 15.0, release: 10.0, retreat: 30.0}
