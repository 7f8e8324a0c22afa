# A tiny study over the demo room (8 offline plans, seconds):
#   covplan ablate missions/studies/demo_tiny.yaml
# Outputs go to missions/studies/demo-tiny/.
name: demo-tiny
base: ../demo.yaml
seeds: [1, 2]
axes:
  stitching.plugin: [classic_tsp, modified_tsp]
  robot.coverage_width: [0.5, 1.0]
mode: plan
metrics: [path_length_m, turns, coverage_ratio, planning_time_s]
