# Scenario 1: the map matches the world. A 10 x 6 m room with a column; no re-plan expected.
name: s1-match
seed: 11
area:
  polygon: [[0, 0], [10, 0], [10, 6], [0, 6]]
  holes: [[[4.5, 2.5], [5.5, 2.5], [5.5, 3.5], [4.5, 3.5]]]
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
