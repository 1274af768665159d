# Paper Fig. 3: the user warps the camera's reference path at run time. The drone follows
# a straight rail beside a walker; at t = 7 s the rail is replaced by one that bulges out
# (2 m further from the walker) and up (0.8 m) over x = 6..12 m, just ahead of the drone,
# so the contour error jumps at the change and then converges to the new rail.
name: rail_warp
description: >-
  One drone on a straight 16 m rail beside an actor walking 14 m at 1 m/s; at 7 s the rail is
  warped outwards and upwards ahead of the drone (RailChange).
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-6.0, -10.0, 0.0], max_corner: [20.0, 5.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [14.0, 0.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: dolly
    yaw_deg: 76.0
    gimbal_pitch_deg: 15.0
    shot:
      rail: [[-1.0, -4.0, 2.0], [15.0, -4.0, 2.0]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 4.0}
events:
  - type: rail_change
    time_s: 7.0
    drone: 0
    rail:
      - [-1.0, -4.0, 2.0]
      - [6.0, -4.0, 2.0]
      - [9.0, -6.0, 2.8]
      - [12.0, -4.0, 2.0]
      - [15.0, -4.0, 2.0]
