# Paper Fig. 6: one subject filmed by two drones at once. The close-up drone flies 3 m from
# the subject, the wide drone 6.5 m away on the same side and only 0.6 m higher, so the
# close-up drone sits in the middle of the wide drone's image; only the mutual-visibility
# cost (eq. 10) makes the wide drone re-plan to an unobstructed view.
name: two_drone_visibility
description: >-
  Two drones on parallel rails on the same side of an actor who walks 6 m, waits 2 s and
  walks back; the close-up drone is in the wide drone's field of view unless mutual
  visibility is penalised.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-5.0, -11.0, 0.0], max_corner: [11.0, 4.0, 6.0]}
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
    start_position: [0.0, -3.0, 1.8]   # on the rail, level with the subject
    yaw_deg: 90.0
    gimbal_pitch_deg: 17.0
    shot:
      rail: [[-1.0, -3.0, 1.8], [7.0, -3.0, 1.8]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 3.0}
  - name: wide
    start_position: [0.0, -6.5, 2.4]
    yaw_deg: 90.0
    gimbal_pitch_deg: 13.0
    shot:
      rail: [[-1.0, -6.5, 2.4], [7.0, -6.5, 2.4]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 6.5}
