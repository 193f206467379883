# The barn pipeline, seven nodes: the depth camera's driver publishes raw frames on
# /barn/camera/points (and the simulator's ground truth on /barn/truth/body_size); the
# filter crops, cleans and voxelizes them onto /barn/points_filtered; the segmenter
# finds the ground and the clusters and publishes /barn/clusters (ground-aligned frame)
# and /barn/ground_plane; the VFH classifier keeps the animal's cluster
# (/barn/animal/points, /barn/animal/detections); the ICP stitcher registers its views
# into one model (/barn/animal/model, every `views` views); the mesher meshes the model
# (/barn/animal/mesh, /barn/animal/mesh_raw); the measurer measures it and publishes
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
    exec: "vfh_classifier"
    name: "vfh_classifier"
    namespace: "/barn"
    output: "screen"
    param:
    # The camera in the segmenter's ground frame: straight above the origin at its
    # height (camera_driver's default position is 1.2 m up).
    - {name: "viewpoint", value: "[0.0, 0.0, 1.2]"}

- node:
    pkg: "livestock_perception"
    exec: "icp_stitcher"
    name: "icp_stitcher"
    namespace: "/barn"
    output: "screen"
    remap:
    # The classifier's accepted cluster, one view per frame.
    - {from: "clusters", to: "animal/points"}
    param:
    - {name: "mode", value: "sequence"}
    - {name: "views", value: "10"}

- node:
    pkg: "livestock_perception"
    exec: "mesher"
    name: "mesher"
    namespace: "/barn"
    output: "screen"

- node:
    pkg: "livestock_perception"
    exec: "measurer"
    name: "measurer"
    namespace: "/barn"
    output: "screen"
    param:
    # The stitched model carries no label field: every point is the animal.
    - {name: "input.label", value: "-1"}
    - {name: "species", value: "$(var species)"}
