# Paper Table I, Area 4 (in the spirit of the paper's Section V: random simple polygon, 11 vertices).
# Generated once (numpy default_rng seed 14, star-shaped: 11 sorted random angles, radii
# U(0.45, 1) x 18 m, rounded to 1 cm, translated to the origin) and written inline here.
# Robot: a 0.5 m coverage swath (sweep spacing = swath), e.g. a Create 2 base whose LiDAR map
# is considered complete 0.25 m either side of its track; same width for every paper area.
name: paper-area4
seed: 4
area:
  simplify: douglas_peucker   # the paper's Douglas-Peucker
  polygon: [[29.2, 22.48], [18.35, 29.37], [12.28, 31.24], [9.95, 22.2], [7.35, 19.44], [0.0, 16.46],
            [10.88, 9.5], [11.79, 10.41], [15.2, 0.0], [28.79, 7.42], [34.2, 14.02]]
start: [29.2, 22.48]   # the first boundary vertex (the ablation study's default start)
robot: {plugin: simulated, coverage_width: 0.5}
decomposition: {plugin: msa_ear_clip}
pattern: {plugin: boustrophedon, gap_spurs_to: null, walls: spurs}   # the paper's plain patterns: no fills, no perimeter pass
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
