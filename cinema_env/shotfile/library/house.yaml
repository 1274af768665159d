# Paper Fig. 8: a multi-view, multi-person shot on a film set. Two actors walk into a
# roofless house through its south door, stop inside, and walk out again; a wide drone
# south of the house and a door drone south-east of the door film them, and the subject
# focus is changed mid-shot. As in the paper, the drones' speeds are driven by the
# subjects' motion (beta = 0). Rails keep >= 1.5 m from the walls. The door rail is high
# enough (5.4-5.8 m) to see over the 2.6 m walls into the house's east half, where the lead
# waits: `cinema check` finds each actor hidden from its best path along that rail in at most
# 5 % of the take (13 % from the earlier rail, 0.8 m lower, and from there every sight line to
# the waiting lead crossed the east or the south wall).
name: house
description: >-
  Two drones, two actors walking into and out of a 6 x 5 m house through its door; the door
  drone refocuses from the first to the second actor at 12 s and the wide drone switches to
  a two-shot of the pair standing outside at 24.5 s.
duration_s: 30.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-12.0, -15.0, 0.0], max_corner: [10.0, 8.0, 7.0]}
sensor_noise: {actor_position_std_m: 0.02}
obstacles:
  - type: house
    origin: [0.0, 0.0]        # walls span x in [-3, 3], y in [-2.5, 2.5]
    size: [6.0, 5.0]
    height_m: 2.6
    door_side: south          # door centred at (0, -2.5), 1.2 m wide, 2.1 m high
    door_width_m: 1.2
    door_height_m: 2.1
actors:
  - name: lead
    motion:
      type: waypoints
      # approach, through the door, wait inside, back out through the door, leave
      waypoints: [[-5.0, -8.0], [0.0, -5.0], [0.0, -1.0], [1.2, 0.5],
                  [0.0, -1.0], [0.0, -5.0], [0.0, -8.8]]
      speeds_m_s: 1.0
      pauses_s: [0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0]
  - name: second
    color: [0.25, 0.45, 0.85, 1.0]
    motion:
      type: waypoints
      waypoints: [[-6.0, -7.0], [0.0, -5.0], [0.0, -1.0], [-1.2, 0.5],
                  [0.0, -1.0], [0.0, -5.0], [0.0, -7.3]]
      speeds_m_s: 1.0
      pauses_s: [0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]
      start_time_s: 2.5
drones:
  - name: wide
    start_position: [-1.0, -12.5, 2.8]   # mid-rail: out of the door drone's first image
    yaw_deg: 104.0
    gimbal_pitch_deg: 21.0
    shot:
      rail: [[-8.0, -12.0, 2.8], [-1.0, -12.5, 2.8], [6.0, -12.0, 2.8]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 9.0}
  - name: door
    yaw_deg: -158.0
    gimbal_pitch_deg: 20.0
    shot:
      rail: [[6.2, -4.0, 5.8], [6.5, -6.0, 5.6], [7.0, -9.0, 5.4]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 6.5}
events:
  - type: framing_change      # refocus: the door drone follows the second actor in
    time_s: 12.0
    drone: 1
    framing:
      - {subject: 1, pixel: [571.0, 200.0], distance_m: 6.5}
  - type: framing_change      # the wide drone frames both actors once they stand outside
    time_s: 24.5              # nearly in single file: side by side near the centre
    drone: 0
    framing:
      - {subject: 0, pixel: [381.0, 249.0], distance_m: 6.6}
      - {subject: 1, pixel: [469.0, 232.0], distance_m: 7.5}
