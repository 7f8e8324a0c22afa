# The demo mission: an L-shaped room with one obstacle, planned with the paper's methods.
name: demo-room
seed: 7
area:
  polygon: [[0, 0], [12, 0], [12, 8], [6, 8], [6, 5], [0, 5]]   # outer boundary, metres
  holes: [[[2, 1], [3, 1], [3, 2], [2, 2]]]                     # optional obstacles
start: [0, 0]
robot:
  plugin: simulated
  coverage_width: 0.5        # swath width in metres; sweep spacing defaults to it
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
slam: {plugin: particle_filter}
