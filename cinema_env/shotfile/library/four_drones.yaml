# Paper Fig. 7's timing set-up: four drones and two subjects, with framing, mutual
# visibility and collision avoidance all active, and rails designed to force avoidance.
# Two actors walk side by side along +x; on each side two drones fly rails that cross at
# the same height at x = 6 m, which they reach together because all progress with the
# actors. The sides are layered in height so that no drone is in another's image: the south
# pair flies high (6 m) and looks steeply down, so the north drones stay above its images;
# the north pair flies low, the near rail climbing to 3.4 m where the far one descends to
# 1.6 m (as in crossing_rails), and looks up at nothing but sky above the south drones'
# depression angle.
name: four_drones
description: >-
  Four drones in two pairs of crossing rails on either side of two actors walking 12 m in
  parallel at 1 m/s; every pair must avoid each other at its crossing, and the high south
  pair and the low north pair keep out of each other's images.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-6.0, -11.0, 0.0], max_corner: [18.0, 11.0, 7.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: north_walker
    motion:
      type: waypoints
      waypoints: [[0.0, 1.0], [12.0, 1.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
  - name: south_walker
    color: [0.25, 0.45, 0.85, 1.0]
    motion:
      type: waypoints
      waypoints: [[0.0, -1.0], [12.0, -1.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: south_near
    yaw_deg: 80.0
    gimbal_pitch_deg: 65.0
    shot:
      rail: [[-1.0, -3.0, 6.0], [13.0, -5.0, 6.0]]
      beta: 0.1
      framing:
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 5.5}
  - name: south_far
    yaw_deg: 80.0
    gimbal_pitch_deg: 50.0
    shot:
      rail: [[-1.0, -5.0, 6.0], [13.0, -3.0, 6.0]]
      beta: 0.1
      framing:
        - {subject: 1, pixel: [285.0, 240.0], distance_m: 6.5}
  - name: north_near
    yaw_deg: -68.0
    gimbal_pitch_deg: 30.0
    shot:
      rail: [[-1.0, 3.5, 3.4], [13.0, 6.0, 1.6]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [571.0, 200.0], distance_m: 4.0}
  - name: north_far
    yaw_deg: -95.0
    gimbal_pitch_deg: 5.0
    shot:
      rail: [[-1.0, 6.0, 1.6], [13.0, 3.5, 3.4]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.0}
