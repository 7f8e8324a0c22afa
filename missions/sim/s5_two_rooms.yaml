# Scenario 5: a 20 x 10 m two-room world (two 10 x 10 m rooms, a 1.5 m door in the wall between),
# the map matching the world: the SLAM accuracy check of a full coverage run.
name: s5-two-rooms
seed: 15
area:
  polygon: [[0, 0], [9.9, 0], [9.9, 4.25], [10.1, 4.25], [10.1, 0], [20, 0], [20, 10], [10.1, 10],
            [10.1, 5.75], [9.9, 5.75], [9.9, 10], [0, 10]]
start: [0.5, 0.5]
robot:
  plugin: simulated
  coverage_width: 0.5
  sweep_spacing: 0.45       # 10 % overlap: a noisy estimate must not open gaps between sweeps
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
# The SLAM accuracy settings (benchmarks/bench_online.py, mission seeds 15/16/17: ATE 0.027/0.027/0.014 m;
# GMapping's defaults gave 0.149/0.142/0.140). GMapping's 1 m / 0.5 rad update thresholds leave the
# pose to odometry over two sweep lines and every turn; freeSide keeps the 0.2 m wall's room-2 face
# off its mapped room-1 face at the door; wallAlong measures returns to the walls, not to the cells'
# mean returns, so the likelihood can be sharp (ogain 1) without the grid's spacing in it.
slam:
  plugin: particle_filter
  linearUpdate: 0.1
  angularUpdate: 0.1
  freeSide: true
  wallAlong: 1.0
  ogain: 1.0
