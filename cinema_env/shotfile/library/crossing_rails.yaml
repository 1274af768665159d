# Paper Fig. 4: two drones whose rails cross. Both film the same walker and progress with
# it, so they reach the crossing point (5, -4.5, 2.5) at about the same time and at the same
# height: only the collision constraints (eq. 9), shared between the drones' plans, keep
# them apart. Each rail is level (2.5 m) for 4 m around the crossing and climbs where it comes
# near and descends where it goes far, so the far drone looks up past the near one, which
# stays above its image.
name: crossing_rails
description: >-
  Two drones on straight 11 m rails that cross at the same height beside an actor walking
  10 m at 1 m/s; they reach the crossing together and must avoid each other, the near one
  always higher than the far one.
duration_s: 16.0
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
  - name: near_to_far
    yaw_deg: 90.0
    gimbal_pitch_deg: 20.0
    shot:
      rail: [[0.0, -3.0, 3.4], [3.0, -3.9, 2.5], [7.0, -5.1, 2.5], [10.0, -6.0, 1.6]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 4.0}
  - name: far_to_near
    yaw_deg: 90.0
    gimbal_pitch_deg: 10.0
    shot:
      rail: [[0.0, -6.0, 1.6], [3.0, -5.1, 2.5], [7.0, -3.9, 2.5], [10.0, -3.0, 3.4]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [571.0, 200.0], distance_m: 5.0}
