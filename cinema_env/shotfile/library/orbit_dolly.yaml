# Two drones on one actor: a high orbit carried along with the actor, beside a low world dolly.
# The orbiter circles 4.5 m above the actor and the dolly films it from 1 m above the ground,
# so each drone stays out of the other's image: seen from the dolly the orbiter is more than
# half the image's height above the actor, seen from the orbiter the dolly is far below it.
name: orbit_dolly
description: >-
  An actor walks 10 m east at 0.6 m/s. drone_0 orbits it at 3 m radius, 4.5 m above its centre,
  counter-clockwise at 12 deg/s from behind it (216 degrees); drone_1 slides along a world dolly rail 5 m to
  the actor's right (south), 1 m above the ground. Each frames the actor at its image centre.
duration_s: 18.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-8.0, -8.0, 0.0], max_corner: [18.0, 8.0, 7.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [10.0, 0.0]]
      speeds_m_s: 0.6
      start_time_s: 1.0
drones:
  - name: orbiter
    yaw_deg: 0.0
    gimbal_pitch_deg: 56.0
    shot:
      subject_rail:
        type: orbit
        subject: 0
        radius_m: 3.0
        height_m: 4.5
        angular_speed_deg_s: 12.0
        direction: ccw
        start_bearing_deg: 180.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.41}
  - name: dolly
    yaw_deg: 90.0
    gimbal_pitch_deg: 0.0
    shot:
      rail: [[-1.0, -5.0, 1.0], [5.0, -5.0, 1.0], [13.0, -5.0, 1.0]]
      beta: 0.06
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.0}
