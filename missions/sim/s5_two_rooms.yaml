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
# The particle filter's 'accurate' preset: 0.1 m / 0.1 rad updates (GMapping's 1 m / 0.5 rad leave
# the pose to odometry over two sweep lines and every turn), freeSide (the 0.2 m wall's room-2 face
# is not matched to its mapped room-1 face at the door), wallAlong and ogain 1 (returns measured to
# the walls, so the likelihood can be sharp); docs/results.md has the ATE with and without it.
slam: {plugin: particle_filter, preset: accurate}
