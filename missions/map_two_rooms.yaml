# Planning over a ROS map_server occupancy map: two rooms joined by a door, a table and a pillar.
name: two-rooms-map
seed: 1
area:
  file: maps/two_rooms.yaml          # PGM + YAML, as map_server writes them
  simplify_tolerance: 0.1            # Douglas-Peucker, metres
  min_hole_area: 0.02                # obstacles smaller than this are sensor noise
  min_component_area: 1.0            # free specks smaller than this are dropped
  clean_radius: 0.1                  # morphological opening of the free space
start: [1.0, 1.0]                    # free space connected to the start is planned
robot:
  plugin: simulated
  coverage_width: 0.4
decomposition: {plugin: msa_ear_clip}
stitching: {plugin: modified_tsp}
transit: {plugin: visibility}
slam: {plugin: odometry}
