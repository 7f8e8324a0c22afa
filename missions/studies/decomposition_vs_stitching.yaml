# Decomposition x stitching over the 42 real areas (every feature of /work/shared/data/areas/*.geojson),
# offline plans only:  covplan ablate missions/studies/decomposition_vs_stitching.yaml
# Outputs go to missions/studies/decomposition-vs-stitching/ (results.sqlite, results.csv, summary.md, figures/).
name: decomposition-vs-stitching
base: ../demo.yaml                                   # robot, transit and SLAM settings of the demo
areas: [../../../shared/data/areas/*.geojson]        # replaces the demo's area; one area per feature
seeds: [1, 2, 3]
overrides:
  robot.coverage_width: 1.0                          # the fields are hectares: a 1 m swath keeps runs short
axes:
  decomposition.plugin: [bcd, msa_ear_clip]
  stitching.plugin: [classic_tsp, modified_tsp, optimal]
mode: plan
metrics: [path_length_m, turns, coverage_ratio, planning_time_s, length_ratio, transit_length_m]
