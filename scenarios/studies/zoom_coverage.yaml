# The zoom trade-off study (cinema_env.zoom): the front camera films an actor 3 m away from a
# short dolly rail while two other drones hold their marks 2.8 m either side of the actor and
# 2 m behind, filming a second actor further back. At the widest crop (80 degrees) both
# stand inside the front camera's image wherever on its rail it frames the actor: panning
# clears one side only by pushing the other deeper, and sliding sideways brings one of them
# in. A fixed lens must choose between framing the actor and keeping the drones out of the
# picture; a zoom of about 1.8 narrows the view past both of them. The two back drones plan
# with the paper's viewer-only visibility cost (they do not step out of the front camera's
# image for it), so the front camera alone must solve its conflict.
name: zoom_coverage
description: >-
  A front camera 3 m from an actor with two drones on their marks either side behind the
  actor, inside its widest view: only a narrower field of view frames the actor without them.
duration_s: 20.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-8.0, -7.0, 0.0], max_corner: [8.0, 11.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
actors:
  - name: lead
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [0.0, 0.0]]
      speeds_m_s: 0.3
      pauses_s: [1.0, 1.0, 1.0, 0.0]
  - name: background
    color: [0.25, 0.45, 0.85, 1.0]
    motion:
      type: waypoints
      waypoints: [[0.0, 7.0], [0.5, 7.0], [0.0, 7.0]]
      speeds_m_s: 0.2
drones:
  - name: front
    start_position: [0.0, -3.0, 1.5]
    yaw_deg: 90.0
    gimbal_pitch_deg: 11.0
    zoom: {range: [1.0, 2.5], rate_per_s: 1.0, start: 1.0}
    shot:
      rail: [[-1.5, -3.0, 1.5], [1.5, -3.0, 1.5]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 3.0}
  - name: left
    start_position: [-2.8, 2.0, 2.0]
    yaw_deg: 55.0
    gimbal_pitch_deg: 10.0
    shot:
      rail: [[-3.3, 2.0, 2.0], [-2.3, 2.0, 2.0]]
      beta: 0.0
      visibility: paper
      framing:
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 5.0}
  - name: right
    start_position: [2.8, 2.0, 2.0]
    yaw_deg: 125.0
    gimbal_pitch_deg: 10.0
    shot:
      rail: [[2.3, 2.0, 2.0], [3.3, 2.0, 2.0]]
      beta: 0.0
      visibility: paper
      framing:
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 5.0}
