# Robots and radios of scripts/load_test.sh (propeml_load_test's defaults):
# three tf robots whose pose is map -> robotK/lidar (the LiDAR frame: the
# load test publishes that transform at every scan) and a static base at the
# tunnel's mouth. Loaded into the node's namespace after config/propeml.yaml.
robots:
  - id: robot1
    pose_source: tf
    frame: robot1/lidar
  - id: robot2
    pose_source: tf
    frame: robot2/lidar
  - id: robot3
    pose_source: tf
    frame: robot3/lidar
static_radios:
  - id: base
    kind: base
    position_m: [1.0, 0.0, 1.5]
