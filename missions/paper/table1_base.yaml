# Base mission of the Table I study: the paper's settings; the study swaps in each area of
# areas.geojson (the same five polygons as area1..area5.yaml). No start point: each area
# starts at its first boundary vertex, as in area1..area5.yaml.
# Robot: a 0.5 m coverage swath (sweep spacing = swath) for every area.
name: paper-table1
seed: 0
area: {file: areas.geojson, feature: area1, simplify: douglas_peucker}   # the paper's Douglas-Peucker
robot: {plugin: simulated, coverage_width: 0.5}
decomposition: {plugin: msa_ear_clip}
pattern: {plugin: boustrophedon, gap_spurs_to: null, walls: spurs}   # the paper's plain patterns: no fills, no perimeter pass
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
