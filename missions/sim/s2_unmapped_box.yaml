# Scenario 2: an unmapped 2 x 2 m box in the middle of the room. The map does not know it; the
# robot must see it, never touch it, and re-plan over what is left.
name: s2-unmapped-box
seed: 12
area:
  polygon: [[0, 0], [10, 0], [10, 6], [0, 6]]
start: [0.5, 0.5]
robot:
  plugin: simulated
  coverage_width: 0.5
  sweep_spacing: 0.45       # 10 % overlap: a noisy estimate must not open gaps between sweeps
  world:
    polygon: [[0, 0], [10, 0], [10, 6], [0, 6]]
    holes: [[[4, 2], [6, 2], [6, 4], [4, 4]]]
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
# the particle filter's simulation settings, as in s5_two_rooms.yaml (there: why each)
slam: {plugin: particle_filter, preset: accurate}
