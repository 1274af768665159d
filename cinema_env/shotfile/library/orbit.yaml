# An orbit: one drone circles an actor who walks 9 m east, the circle carried along by the
# actor's Kalman estimate (a subject-relative rail, re-placed every control step).
name: orbit
description: >-
  One drone orbits a walking actor at 4 m radius, 1.5 m above the actor's centre, counter-
  clockwise at 15 deg/s (a quarter turn every 6 s) from behind the actor; the actor walks 9 m
  east at 0.6 m/s; subject framed at the image centre.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-8.0, -8.0, 0.0], max_corner: [16.0, 8.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [9.0, 0.0]]
      speeds_m_s: 0.6
      start_time_s: 1.0
drones:
  - name: orbiter
    yaw_deg: 0.0             # towards the actor (the drone starts behind it, to the west)
    gimbal_pitch_deg: 20.0   # positive down
    shot:
      subject_rail:
        type: orbit
        subject: 0
        radius_m: 4.0
        height_m: 1.5
        angular_speed_deg_s: 15.0
        direction: ccw
        start_bearing_deg: 180.0   # behind the actor (0 is ahead, 90 its left)
      beta: 0.4
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 4.27}
