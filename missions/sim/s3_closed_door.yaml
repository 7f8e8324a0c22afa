# Scenario 3: two rooms joined by a 1 m door that the map shows open but the world has closed.
# The robot finds the door shut and re-plans over what it can still reach (the left room).
name: s3-closed-door
seed: 13
area:
  polygon: [[0, 0], [5.9, 0], [5.9, 2.5], [6.1, 2.5], [6.1, 0], [12, 0], [12, 6], [6.1, 6],
            [6.1, 3.5], [5.9, 3.5], [5.9, 6], [0, 6]]
start: [0.5, 0.5]
robot:
  plugin: simulated
  coverage_width: 0.5
  sweep_spacing: 0.45       # 10 % overlap: a noisy estimate must not open gaps between sweeps
  world:                       # the same rooms, door closed: only the left room is reachable
    polygon: [[0, 0], [5.9, 0], [5.9, 6], [0, 6]]
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
# the particle filter's simulation settings, as in s5_two_rooms.yaml (there: why each)
slam: {plugin: particle_filter, preset: accurate}
