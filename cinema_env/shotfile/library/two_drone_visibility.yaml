# Paper Fig. 6: one subject filmed by two drones at once. The close-up drone's rail runs 3 m
# from the subject's path, in the middle of the wide drone's image (6.5 m away on the same
# side, 0.6 m higher), and 5 m past the walk at either end. Its 3 m framing distance pulls it
# into the wide shot; only the cooperative mutual-visibility cost keeps it beside the wide
# view, framing the subject from a little further away. It starts just out of that view.
name: two_drone_visibility
description: >-
  Two drones on parallel rails on the same side of an actor who walks 6 m, waits 2 s and
  walks back; the close-up drone starts in the wide drone's image and must step aside along
  its long rail for both shots to be clean.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-9.0, -11.0, 0.0], max_corner: [15.0, 4.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: subject
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [6.0, 0.0], [0.0, 0.0]]
      speeds_m_s: 0.8
      pauses_s: [0.0, 2.0, 0.0]
drones:
  - name: close_up
    start_position: [-3.5, -3.0, 1.8]  # on the rail, just out of the wide drone's image
    yaw_deg: 41.0
    gimbal_pitch_deg: 17.0
    shot:
      rail: [[-6.0, -3.0, 1.8], [12.0, -3.0, 1.8]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 3.0, distance_weight: 0.1}
  - name: wide
    start_position: [0.0, -6.5, 2.4]
    yaw_deg: 90.0
    gimbal_pitch_deg: 13.0
    shot:
      rail: [[-1.0, -6.5, 2.4], [7.0, -6.5, 2.4]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 6.5}
