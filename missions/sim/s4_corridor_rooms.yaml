# Scenario 4: a corridor with rooms off it, like the paper's Area 5 (a 2D corridor layout).
name: s4-corridor-rooms
seed: 14
area:
  polygon: [[0, 0], [20, 0], [20, 2], [17, 2], [17, 6], [13, 6], [13, 2], [11, 2], [11, 6],
            [7, 6], [7, 2], [5, 2], [5, 6], [1, 6], [1, 2], [0, 2]]
start: [0.5, 0.5]
robot:
  plugin: simulated
  coverage_width: 0.5
  sweep_spacing: 0.45       # 10 % overlap: a noisy estimate must not open gaps between sweeps
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
# the particle filter's simulation settings, as in s5_two_rooms.yaml (there: why each)
slam: {plugin: particle_filter, preset: accurate}
