# Eight drones, four subjects: four_drones' layout twice, 30 m apart along x (two pairs
# of walkers in one take). Within each group the south pair flies high and looks steeply
# down and the north pair flies low with crossing heights, as in four_drones; the groups
# stay out of each other's images because every camera looks across the walk (north or
# south) while the other group is 18 m or more along it.
name: eight_drones
description: 'Eight drones film two pairs of actors walking 12 m in parallel at 1 m/s, 30 m apart along
  x: at each pair, two pairs of crossing rails (a high, steep south pair and a low north pair) as in four_drones,
  the two groups out of each other''s images by distance and direction.'
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume:
  min_corner: [-6.0, -11.0, 0.0]
  max_corner: [48.0, 11.0, 7.0]
sensor_noise: {actor_position_std_m: 0.02}
actors:
- name: west_north_walker
  motion:
    type: waypoints
    waypoints:
    - [0.0, 1.0]
    - [12.0, 1.0]
    speeds_m_s: 1.0
    start_time_s: 1.0
- name: west_south_walker
  color: [0.25, 0.45, 0.85, 1.0]
  motion:
    type: waypoints
    waypoints:
    - [0.0, -1.0]
    - [12.0, -1.0]
    speeds_m_s: 1.0
    start_time_s: 1.0
- name: east_north_walker
  motion:
    type: waypoints
    waypoints:
    - [30.0, 1.0]
    - [42.0, 1.0]
    speeds_m_s: 1.0
    start_time_s: 1.0
- name: east_south_walker
  color: [0.25, 0.45, 0.85, 1.0]
  motion:
    type: waypoints
    waypoints:
    - [30.0, -1.0]
    - [42.0, -1.0]
    speeds_m_s: 1.0
    start_time_s: 1.0
drones:
- name: west_south_near
  yaw_deg: 80.0
  gimbal_pitch_deg: 65.0
  shot:
    rail:
    - [-1.0, -3.0, 6.0]
    - [13.0, -5.0, 6.0]
    beta: 0.1
    framing:
    - subject: 1
      pixel: [428.0, 240.0]
      distance_m: 5.5
- name: west_south_far
  yaw_deg: 80.0
  gimbal_pitch_deg: 50.0
  shot:
    rail:
    - [-1.0, -5.0, 6.0]
    - [13.0, -3.0, 6.0]
    beta: 0.1
    framing:
    - subject: 1
      pixel: [285.0, 240.0]
      distance_m: 6.5
- name: west_north_near
  yaw_deg: -68.0
  gimbal_pitch_deg: 30.0
  shot:
    rail:
    - [-1.0, 3.5, 3.4]
    - [13.0, 6.0, 1.6]
    beta: 0.1
    framing:
    - subject: 0
      pixel: [571.0, 200.0]
      distance_m: 4.0
- name: west_north_far
  yaw_deg: -95.0
  gimbal_pitch_deg: 5.0
  shot:
    rail:
    - [-1.0, 6.0, 1.6]
    - [13.0, 3.5, 3.4]
    beta: 0.1
    framing:
    - subject: 0
      pixel: [428.0, 240.0]
      distance_m: 5.0
- name: east_south_near
  yaw_deg: 80.0
  gimbal_pitch_deg: 65.0
  shot:
    rail:
    - [29.0, -3.0, 6.0]
    - [43.0, -5.0, 6.0]
    beta: 0.1
    framing:
    - subject: 3
      pixel: [428.0, 240.0]
      distance_m: 5.5
- name: east_south_far
  yaw_deg: 80.0
  gimbal_pitch_deg: 50.0
  shot:
    rail:
    - [29.0, -5.0, 6.0]
    - [43.0, -3.0, 6.0]
    beta: 0.1
    framing:
    - subject: 3
      pixel: [285.0, 240.0]
      distance_m: 6.5
- name: east_north_near
  yaw_deg: -68.0
  gimbal_pitch_deg: 30.0
  shot:
    rail:
    - [29.0, 3.5, 3.4]
    - [43.0, 6.0, 1.6]
    beta: 0.1
    framing:
    - subject: 2
      pixel: [571.0, 200.0]
      distance_m: 4.0
- name: east_north_far
  yaw_deg: -95.0
  gimbal_pitch_deg: 5.0
  shot:
    rail:
    - [29.0, 6.0, 1.6]
    - [43.0, 3.5, 3.4]
    beta: 0.1
    framing:
    - subject: 2
      pixel: [428.0, 240.0]
      distance_m: 5.0
