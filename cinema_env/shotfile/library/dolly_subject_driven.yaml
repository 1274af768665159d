# A dolly shot: one drone slides along a near-straight rail beside a walking actor.
# beta = 0: no reward for rail progress; the drone moves along the rail only as far as
# framing the walker demands: the drone's speed is driven by the subject's motion (as in
# the paper's Fig. 8 shot).
name: dolly_subject_driven
description: >-
  The dolly shot with beta = 0: one drone on a 14 m rail 4 m beside an actor walking 12 m
  at 1 m/s, moving along the rail only as the framing (left third, lead room) demands.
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
      beta: 0.0
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 4.0}
