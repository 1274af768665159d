# The four_drones shot (two pairs of crossing rails either side of two actors walking
# side by side, the south pair high and looking steeply down, the north pair low) with six
# 0.5 m, 4 m tall pillars between the rails and the actors, three per side: every drone
# avoids its partner, keeps clear of the pillars, keeps its framed subject unoccluded (the
# planner's obstacle rows and occlusion cost) and keeps out of the other drones' images at
# once. Also the timing set-up with static obstacles
# (cinema bench-mpcc --scenario four_drones_pillars).
name: four_drones_pillars
description: >-
  The four_drones shot with six 0.5 m, 4 m tall pillars between the rails and the actors,
  three on each side: crossing pairs avoid each other, the pillars and occluded views.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-6.0, -11.0, 0.0], max_corner: [18.0, 11.0, 7.0]}
sensor_noise: {actor_position_std_m: 0.02}
obstacles:
  - {type: cylinder, name: pillar_s1, base_center: [2.0, -2.4, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_s2, base_center: [6.0, -2.4, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_s3, base_center: [10.0, -2.4, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_n1, base_center: [2.0, 2.4, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_n2, base_center: [6.0, 2.4, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_n3, base_center: [10.0, 2.4, 0.0], radius_m: 0.25, height_m: 4.0}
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
