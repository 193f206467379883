# The barn pipeline, as far as it is built: the depth camera's driver publishes raw
# frames on /barn/camera/points (and the simulator's ground truth on
# /barn/truth/body_size); the filter crops, cleans and voxelizes them onto
# /barn/points_filtered; the segmenter finds the ground and the clusters and publishes
# /barn/clusters (ground-aligned frame) and /barn/ground_plane; the measurer measures
# the largest cluster (until the classifier and stitcher exist) and publishes
# /barn/body_size (one track per animal) and /barn/body_size/markers.
#
#   ros2 launch livestock_perception barn.launch.yaml frames:=100
#   launch launch_configs/barn.launch.yaml frames:=100        (without ROS installed)
#
# ROS_DOMAIN_ID comes from the environment, as for any ROS 2 program.
launch:
- arg:
    name: "frames"
    default: "0"
    description: "frames camera_driver publishes before it exits (0: until stopped)"
- arg:
    name: "rate_hz"
    default: "10.0"
    description: "frames per second camera_driver publishes"
- arg:
    name: "species"
    default: "cattle"
    description: "the animal in the simulated scene and the one measured: cattle or sheep"

- node:
    pkg: "livestock_perception"
    exec: "camera_driver"
    name: "camera_driver"
    namespace: "/barn"
    output: "screen"
    # With frames > 0 the camera stops after that many frames, and so does the launch.
    on_exit: "shutdown"
    param:
    - {name: "frames", value: "$(var frames)"}
    - {name: "rate_hz", value: "$(var rate_hz)"}
    - {name: "species", value: "$(var species)"}
    # Tilted 15 degrees down, as a tripod camera is aimed at the animal: the floor under
    # it then lies within the filter's crop (1.5-3.0 m), so the segmenter finds the
    # ground (level, the floor only appears beyond 2.9 m).
    - {name: "camera.pitch_deg", value: "15.0"}

- node:
    pkg: "livestock_perception"
    exec: "filter"
    name: "filter"
    namespace: "/barn"
    output: "screen"
    param:
    # The cattle paper's filter fusion (also the node's default).
    - {name: "chain", value: "[crop,statistical_outlier,voxel_grid]"}

- node:
    pkg: "livestock_perception"
    exec: "segmenter"
    name: "segmenter"
    namespace: "/barn"
    output: "screen"

- node:
    pkg: "livestock_perception"
    exec: "measurer"
    name: "measurer"
    namespace: "/barn"
    output: "screen"
    remap:
    # Until the classifier and stitcher exist: the segmenter's clusters, label 0 (the
    # largest) measured.
    - {from: "animal/model", to: "clusters"}
    param:
    - {name: "input.label", value: "0"}
    - {name: "species", value: "$(var species)"}
