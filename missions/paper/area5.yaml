# Paper Table I, Area 5: a 2D corridor layout with 25 vertices (hand-drawn, metres): a 40 m
# main corridor 3 m wide with three branches up (one ending in an 8 x 7 m room), one branch
# down and a chamfered far corner.
# Robot: a 0.5 m coverage swath (sweep spacing = swath), the same for every paper area.
name: paper-area5
seed: 5
area:
  simplify: douglas_peucker   # the paper's Douglas-Peucker
  polygon: [[0, 0], [12, 0], [12, -8], [15, -8], [15, 0], [39, 0], [40, 1], [40, 3], [36, 3],
            [36, 18], [33, 18], [33, 3], [23, 3], [23, 12], [20, 12], [20, 3], [8, 3], [8, 15],
            [10, 15], [10, 22], [2, 22], [2, 15], [5, 15], [5, 3], [0, 3]]
start: [0, 0]   # the first boundary vertex (the ablation study's default start)
robot: {plugin: simulated, coverage_width: 0.5}
decomposition: {plugin: msa_ear_clip}
pattern: {plugin: boustrophedon, gap_spurs_to: null, walls: spurs}   # the paper's plain patterns: no fills, no perimeter pass
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
