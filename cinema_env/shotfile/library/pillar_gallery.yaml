# Four 0.5 m pillars stand between the drones' rail line and two actors walking east 8 m
# apart; each drone follows its own actor (beta = 0.1), so every sight line sweeps across
# the pillars. The occlusion cost (cinema_env/occlusion.py) makes the planner climb, lag
# or lead so that no pillar hides the framed subject; `subject_unoccluded_fraction`
# measures it.
name: pillar_gallery
description: >-
  Two drones on one rail line 4.3 m south of two actors walking east 8 m apart at 1 m/s,
  with four 0.5 m, 4 m tall pillars 2 m in front of the actors' path.
duration_s: 16.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-12.0, -9.0, 0.0], max_corner: [18.0, 5.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
obstacles:
  - {type: cylinder, name: pillar_a, base_center: [-5.0, -2.2, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_b, base_center: [2.0, -2.2, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_c, base_center: [5.5, -2.0, 0.0], radius_m: 0.25, height_m: 4.0}
  - {type: cylinder, name: pillar_d, base_center: [9.0, -2.1, 0.0], radius_m: 0.25, height_m: 4.0}
actors:
  - name: east_walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [12.0, 0.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
  - name: west_walker
    color: [0.25, 0.45, 0.85, 1.0]
    motion:
      type: waypoints
      waypoints: [[-8.0, 0.0], [4.0, 0.0]]
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: east_camera
    yaw_deg: 76.0
    gimbal_pitch_deg: 15.0
    shot:
      rail: [[-1.0, -4.3, 2.0], [13.0, -4.3, 2.0]]
      beta: 0.1
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 4.5}
  - name: west_camera
    yaw_deg: 76.0
    gimbal_pitch_deg: 15.0
    shot:
      rail: [[-9.0, -4.3, 2.0], [5.0, -4.3, 2.0]]
      beta: 0.1
      framing:
        - {subject: 1, pixel: [285.0, 200.0], distance_m: 4.5}
