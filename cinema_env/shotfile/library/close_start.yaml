# Two drones start 0.46 m apart, well inside each other's keep-out ellipsoid (value 0.26):
# no plan from there has zero slack. The slack monitor (controllers/slack_recovery.py)
# accepts the plans that lead out, so the drones separate within about a second and then
# fly their rails beside a walking actor. Each frames the walker on the side of its image
# away from the other drone, so neither needs the other in view (`cinema check` passes).
name: close_start
description: >-
  Two drones started 0.46 m apart (inside each other's keep-out ellipsoids) on diverging
  rails beside an actor walking 10 m at 1 m/s; they must separate, then film.
duration_s: 12.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-5.0, -11.0, 0.0], max_corner: [15.0, 4.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [10.0, 0.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: left
    yaw_deg: 90.0
    gimbal_pitch_deg: 15.0
    shot:
      rail: [[0.0, -4.0, 2.0], [10.0, -4.0, 2.0]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [571.0, 200.0], distance_m: 4.0}
  - name: right
    yaw_deg: 90.0
    gimbal_pitch_deg: 15.0
    shot:
      rail: [[0.46, -4.0, 2.0], [10.0, -6.5, 2.0]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 5.0}
