# A follow: one drone holds 4 m behind and 1 m beside an actor who walks and turns, the offset
# carried along by the actor's Kalman estimate and smoothed heading (a subject-relative rail).
name: follow
description: >-
  One drone follows a walking actor 4 m behind, 1 m to its right and 1.5 m above its centre; the
  actor walks 8 m east, turns 45 degrees left and walks on 5.7 m at 1 m/s; subject framed at the
  image centre.
duration_s: 18.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-8.0, -6.0, 0.0], max_corner: [16.0, 10.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [8.0, 0.0], [12.0, 4.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: follower
    yaw_deg: 14.0            # towards the actor (the drone starts behind it, to its right)
    gimbal_pitch_deg: 20.0   # positive down
    shot:
      subject_rail:
        type: follow
        subject: 0
        behind_m: 4.0
        beside_m: -1.0       # negative: to the subject's right
        above_m: 1.5
        initial_heading_deg: 0.0   # the actor faces east before it walks
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 4.39}
