# A dolly shot: one drone slides along a near-straight rail beside a walking actor.
# beta > 0 rewards progress along the rail, so the drone travels the rail on its own
# (with the default theta_dot weight of 0.05, beta = 0.1 asks for about 1 m/s).
name: dolly
description: >-
  One drone on a 14 m dolly rail 4 m beside an actor walking 12 m at 1 m/s; rail progress
  rewarded (beta = 0.1), subject framed on the left third with lead room.
duration_s: 18.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-6.0, -9.0, 0.0], max_corner: [18.0, 5.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [12.0, 0.0]]   # ground points: z = height_m / 2 = 0.9 m
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: dolly
    yaw_deg: 76.0            # towards the actor's start
    gimbal_pitch_deg: 15.0   # positive down
    shot:
      rail: [[-1.0, -4.0, 2.0], [4.0, -4.3, 2.0], [8.0, -4.3, 2.0], [13.0, -4.0, 2.0]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 4.0}
