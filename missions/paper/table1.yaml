# The paper's Table I as a study (`covplan ablate missions/paper/table1.yaml`): the five paper
# areas x {BCD, MSA ear-clip} decompositions x {classic TSP, modified TSP (the paper's),
# optimal} stitching, offline planning only. `python benchmarks/table1.py --out DIR` prints the
# same grid pivoted into the paper's columns (CSV + Markdown).
name: table1
base: table1_base.yaml
areas: [areas.geojson]
seeds: [0]
axes:
  decomposition.plugin: [bcd, msa_ear_clip]
  stitching.plugin: [classic_tsp, modified_tsp, optimal]
mode: plan
metrics: [n_vertices, n_cells, turns, path_length_m, transit_length_m, coverage_ratio, planning_time_s]
