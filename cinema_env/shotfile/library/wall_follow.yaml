# A subject-driven drone (beta = 0) follows an actor walking along a wall. The framing
# distance (7 m) puts the ideal camera position behind the wall, so framing pulls the drone
# about 0.8 m off its rail towards the wall, whose face is 0.6 m from the rail: only the
# planner's static-obstacle rows hold it on this side. The wall is yawed by 2.3 degrees,
# so its face is not axis-aligned.
name: wall_follow
description: >-
  One drone with beta = 0 on a 14 m rail 0.6 m in front of a 20 m wall, filming an actor
  walking 12 m at 1 m/s beside the wall; the framing distance lies behind the wall.
duration_s: 16.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-6.0, -9.0, 0.0], max_corner: [18.0, 5.0, 6.0]}
sensor_noise: {actor_position_std_m: 0.02}
obstacles:
  - {type: box, name: long_wall, center: [6.0, -3.3, 1.5], half_extents: [10.0, 0.1, 1.5], yaw_deg: 2.3}
actors:
  - name: walker
    motion:
      type: waypoints
      waypoints: [[0.0, 0.0], [12.0, 0.0]]   # ground points: z = height_m / 2 = 0.9 m
      speeds_m_s: 1.0
      start_time_s: 1.0
drones:
  - name: follower
    yaw_deg: 70.0
    gimbal_pitch_deg: 15.0
    shot:
      rail: [[-1.0, -2.88, 2.0], [13.0, -2.32, 2.0]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [285.0, 200.0], distance_m: 7.0}
