# Paper Table I, Area 3 (in the spirit of the paper's Section V: random simple polygon, 7 vertices).
# Generated once (numpy default_rng seed 13, star-shaped: 7 sorted random angles, radii
# U(0.45, 1) x 11 m, rounded to 1 cm, translated to the origin) and written inline here.
# Robot: a 0.5 m coverage swath (sweep spacing = swath), e.g. a Create 2 base whose LiDAR map
# is considered complete 0.25 m either side of its track; same width for every paper area.
name: paper-area3
seed: 3
area:
  polygon: [[12.63, 10.11], [7.49, 18.22], [0.0, 0.64], [10.74, 1.59], [14.31, 0.0], [11.84, 3.7], [15.42, 5.28]]
  simplify: douglas_peucker   # the paper's Douglas-Peucker
start: [12.63, 10.11]   # the first boundary vertex (the ablation study's default start)
robot: {plugin: simulated, coverage_width: 0.5}
decomposition: {plugin: msa_ear_clip}
pattern: {plugin: boustrophedon, gap_spurs_to: null, walls: spurs}   # the paper's plain patterns: no fills, no perimeter pass
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
