# Paper Table I, Area 1 (in the spirit of the paper's Section V: random simple polygon, 4 vertices).
# Generated once (numpy default_rng seed 11, star-shaped: 4 sorted random angles, radii
# U(0.45, 1) x 7 m, rounded to 1 cm, translated to the origin) and written inline here.
# Robot: a 0.5 m coverage swath (sweep spacing = swath), e.g. a Create 2 base whose LiDAR map
# is considered complete 0.25 m either side of its track; same width for every paper area.
name: paper-area1
seed: 1
area:
  polygon: [[6.99, 9.74], [2.47, 10.43], [0.0, 0.0], [4.53, 0.26]]
  simplify: douglas_peucker   # the paper's Douglas-Peucker
start: [6.99, 9.74]   # the first boundary vertex (the ablation study's default start)
robot: {plugin: simulated, coverage_width: 0.5}
decomposition: {plugin: msa_ear_clip}
pattern: {plugin: boustrophedon, gap_spurs_to: null, walls: spurs}   # the paper's plain patterns: no fills, no perimeter pass
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
