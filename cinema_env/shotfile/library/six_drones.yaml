# Six drones and two subjects: four_drones' two pairs of crossing rails (a high, steep
# south pair and a low north pair) plus two crane drones 5.5 m up on rails above the
# walkers' paths, each looking steeply down at one walker; every other drone stays beside
# or below a crane's image, and the cranes above the others' images.
name: six_drones
description: >-
  Six drones film two actors walking 12 m in parallel at 1 m/s: two pairs of crossing rails
  on either side (high south, low north) and two cranes 5.5 m above the walkers' paths.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-6.0, -11.0, 0.0], max_corner: [18.0, 11.0, 7.5]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: north_walker
    motion:
      type: waypoints
      waypoints: [[0.0, 1.0], [12.0, 1.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
  - name: south_walker
    color: [0.25, 0.45, 0.85, 1.0]
    motion:
      type: waypoints
      waypoints: [[0.0, -1.0], [12.0, -1.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: south_near
    yaw_deg: 80.0
    gimbal_pitch_deg: 65.0
    shot:
      rail: [[-1.0, -3.0, 6.0], [13.0, -5.0, 6.0]]
      beta: 0.1
      framing:
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 5.5}
  - name: south_far
    yaw_deg: 80.0
    gimbal_pitch_deg: 50.0
    shot:
      rail: [[-1.0, -5.0, 6.0], [13.0, -3.0, 6.0]]
      beta: 0.1
      framing:
        - {subject: 1, pixel: [285.0, 240.0], distance_m: 6.5}
  - name: north_near
    yaw_deg: -68.0
    gimbal_pitch_deg: 30.0
    shot:
      rail: [[-1.0, 3.5, 3.4], [13.0, 6.0, 1.6]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [571.0, 200.0], distance_m: 4.0}
  - name: north_far
    yaw_deg: -95.0
    gimbal_pitch_deg: 5.0
    shot:
      rail: [[-1.0, 6.0, 1.6], [13.0, 3.5, 3.4]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.0}
  - name: crane_north
    yaw_deg: 180.0
    gimbal_pitch_deg: 75.0
    start_position: [2.5, 0.8, 5.5]
    shot:
      rail: [[-3.0, 0.8, 5.5], [13.0, 0.8, 5.5]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.0}
  - name: crane_south
    yaw_deg: 180.0
    gimbal_pitch_deg: 75.0
    start_position: [2.5, -0.8, 5.5]
    shot:
      rail: [[-3.0, -0.8, 5.5], [13.0, -0.8, 5.5]]
      beta: 0.1
      framing:
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 5.0}
