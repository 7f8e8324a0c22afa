# Paper Table I, Area 2 (in the spirit of the paper's Section V: random simple polygon, 5 vertices).
# Generated once (numpy default_rng seed 12, star-shaped: 5 sorted random angles, radii
# U(0.45, 1) x 9 m, rounded to 1 cm, translated to the origin) and written inline here.
# Robot: a 0.5 m coverage swath (sweep spacing = swath), e.g. a Create 2 base whose LiDAR map
# is considered complete 0.25 m either side of its track; same width for every paper area.
name: paper-area2
seed: 2
area:
  polygon: [[7.66, 14.2], [0.0, 10.37], [1.46, 0.0], [9.63, 2.73], [10.49, 4.54]]
  simplify: douglas_peucker   # the paper's Douglas-Peucker
start: [7.66, 14.2]   # the first boundary vertex (the ablation study's default start)
robot: {plugin: simulated, coverage_width: 0.5}
decomposition: {plugin: msa_ear_clip}
pattern: {plugin: boustrophedon, gap_spurs_to: null, walls: spurs}   # the paper's plain patterns: no fills, no perimeter pass
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
