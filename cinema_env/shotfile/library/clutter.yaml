# Unpredictable subjects in clutter: two actors random-walk (seeded by the env's reset)
# among eight 4 m pillars, which occlude the cameras' views; two drones on rails south and
# west of the pillar field follow them (beta = 0), their rails >= 3 m from every pillar.
# Both drones fly at the same height, 6.5 m, a quarter turn apart, and look down at their
# walkers (about 38 degrees at the requested 9 m): another drone at the camera's own height
# lies above the top edge of its image (25 degrees above the optical axis) whenever the camera
# looks down more steeply than about 27 degrees, i.e. unless its walker is more than 11 m
# away across the field. With the west drone 2 m above the south one (6.5 and 4.5 m) and 6 m
# asked of both rails, the south drone stood just inside the top of the west drone's image
# whenever it followed its walker east, and the west drone tilted 20-60 px off its walker to
# keep it out (13.5 and 14.1 px median in two of three seeds); `cinema check` found clear
# poses only with the south drone 6 m along its rail from its walker, which its distance term
# never allowed (`cinema check --distance-tolerance-m 0.5` on that design flags it).
name: clutter
description: >-
  Two random-walking actors in a 10 x 9 m area among eight pillars, filmed from above the
  pillars by a drone south and a drone west of the pillar field at the same height; the
  constant-velocity Kalman filter cannot predict them.
duration_s: 25.0
control_hz: 30.0
physics_hz: 240.0
flight_volume: {min_corner: [-10.0, -10.0, 0.0], max_corner: [10.0, 10.0, 8.0]}
sensor_noise: {actor_position_std_m: 0.02}
obstacles:
  - {type: cylinder, name: pillar_sw, base_center: [-3.0, -3.0, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_s, base_center: [0.0, -3.5, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_se, base_center: [3.0, -3.0, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_w, base_center: [-1.5, 0.0, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_e, base_center: [1.5, 0.0, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_nw, base_center: [-3.0, 3.0, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_n, base_center: [0.0, 3.5, 0.0], radius_m: 0.3, height_m: 4.0}
  - {type: cylinder, name: pillar_ne, base_center: [3.0, 3.0, 0.0], radius_m: 0.3, height_m: 4.0}
actors:
  - name: wanderer_a
    motion:
      type: random
      region_min_xy: [-5.0, -4.5]
      region_max_xy: [5.0, 4.5]
      speed_m_s: 1.0
      start_xy: [-2.0, -1.5]
  - name: wanderer_b
    color: [0.25, 0.45, 0.85, 1.0]
    motion:
      type: random
      region_min_xy: [-5.0, -4.5]
      region_max_xy: [5.0, 4.5]
      speed_m_s: 1.2
      start_xy: [2.0, 1.5]
drones:
  - name: south
    yaw_deg: 56.0
    gimbal_pitch_deg: 35.0
    shot:
      rail: [[-6.0, -6.75, 6.5], [0.0, -7.25, 6.5], [6.0, -6.75, 6.5]]
      beta: 0.0
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 9.0}
  - name: west
    yaw_deg: 35.0
    gimbal_pitch_deg: 35.0
    shot:
      rail: [[-6.75, -6.0, 6.5], [-7.25, 0.0, 6.5], [-6.75, 6.0, 6.5]]
      beta: 0.0
      framing:
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 9.0}
