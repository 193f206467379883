# A three-camera rig in the barn: left (beside the animal, as the barn launch's camera),
# front (ahead and to the left, looking back along the animal) and top (above, looking
# down) see one animal at once. Each camera_driver publishes its frames on
# /barn/NAME/camera/points and its own pose on /tf_static (barn -> NAME_optical); each
# filter cleans its camera's frames onto /barn/NAME/points_filtered (camera frame); the
# ICP stitcher in rig mode pairs the three by stamp, moves them into the barn frame by
# the extrinsics from /tf_static, crops the wall and stall bars away, refines each view
# by ICP, cuts the floor, merges (voxel grid, MLS) and publishes /barn/animal/model (frame barn, z
# up, floor z = 0); the measurer measures it on /barn/body_size.
#
#   ros2 launch livestock_perception rig.launch.yaml frames:=20
#   launch launch_configs/rig.launch.yaml frames:=20        (without ROS installed)
#
# ROS_DOMAIN_ID comes from the environment, as for any ROS 2 program.
launch:
- arg:
    name: "frames"
    default: "0"
    description: "frames each camera publishes before it exits (0: until stopped)"
- arg:
    name: "rate_hz"
    default: "2.0"
    description: "frames per second each camera publishes (a set of three takes the stitcher a few hundred ms)"
- arg:
    name: "sync_tolerance_s"
    default: "0.3"
    description: "clouds whose stamps lie within this are one set, s: the simulated cameras are free-running processes with no common trigger, so their stamps lie up to half a period apart (a hardware-triggered rig: 0.02)"
- arg:
    name: "species"
    default: "cattle"
    description: "the animal in the simulated scene and the one measured: cattle or sheep"

# The cameras: one animal (animal.seed), each its own noise (seed) and frame.
- node:
    pkg: "livestock_perception"
    exec: "camera_driver"
    name: "camera_driver"
    namespace: "/barn/left"
    output: "screen"
    on_exit: "shutdown"
    param:
    - {name: "frames", value: "$(var frames)"}
    - {name: "rate_hz", value: "$(var rate_hz)"}
    - {name: "species", value: "$(var species)"}
    - {name: "seed", value: "11"}
    - {name: "animal.seed", value: "7"}
    - {name: "frame_id", value: "left_optical"}
    - {name: "camera.position", value: "[0.0, -2.2, 1.2]"}
    - {name: "camera.yaw_deg", value: "90.0"}
    - {name: "camera.pitch_deg", value: "15.0"}
- node:
    pkg: "livestock_perception"
    exec: "camera_driver"
    name: "camera_driver"
    namespace: "/barn/front"
    output: "screen"
    param:
    - {name: "frames", value: "$(var frames)"}
    - {name: "rate_hz", value: "$(var rate_hz)"}
    - {name: "species", value: "$(var species)"}
    - {name: "seed", value: "12"}
    - {name: "animal.seed", value: "7"}
    - {name: "frame_id", value: "front_optical"}
    - {name: "camera.position", value: "[2.0, -1.6, 1.4]"}
    - {name: "camera.yaw_deg", value: "141.0"}
    - {name: "camera.pitch_deg", value: "18.0"}
- node:
    pkg: "livestock_perception"
    exec: "camera_driver"
    name: "camera_driver"
    namespace: "/barn/top"
    output: "screen"
    param:
    - {name: "frames", value: "$(var frames)"}
    - {name: "rate_hz", value: "$(var rate_hz)"}
    - {name: "species", value: "$(var species)"}
    - {name: "seed", value: "13"}
    - {name: "animal.seed", value: "7"}
    - {name: "frame_id", value: "top_optical"}
    - {name: "camera.position", value: "[0.0, -0.3, 3.4]"}
    - {name: "camera.yaw_deg", value: "90.0"}
    - {name: "camera.pitch_deg", value: "80.0"}

# The filters keep the camera frame (the stitcher crops in the barn frame).
- node:
    pkg: "livestock_perception"
    exec: "filter"
    name: "filter"
    namespace: "/barn/left"
    output: "screen"
    param:
    - {name: "chain", value: "[statistical_outlier,voxel_grid]"}
- node:
    pkg: "livestock_perception"
    exec: "filter"
    name: "filter"
    namespace: "/barn/front"
    output: "screen"
    param:
    - {name: "chain", value: "[statistical_outlier,voxel_grid]"}
- node:
    pkg: "livestock_perception"
    exec: "filter"
    name: "filter"
    namespace: "/barn/top"
    output: "screen"
    param:
    - {name: "chain", value: "[statistical_outlier,voxel_grid]"}

- node:
    pkg: "livestock_perception"
    exec: "icp_stitcher"
    name: "icp_stitcher"
    namespace: "/barn"
    output: "screen"
    param:
    - {name: "mode", value: "rig"}
    # The first is the reference the others are refined onto.
    - {name: "rig.topics", value: "[left/points_filtered,front/points_filtered,top/points_filtered]"}
    - {name: "rig.world_frame", value: "barn"}
    - {name: "rig.sync_tolerance_s", value: "$(var sync_tolerance_s)"}
    # The race: the back wall (y = 2 m) and the stall bars (y = 0.9 m) out; the floor
    # kept for registration (it holds the views together), cut from the model (z < 3 cm).
    - {name: "rig.crop", value: "[-1.8, 1.8, -0.8, 0.8, -0.05, 2.2]"}
    - {name: "rig.model_min_z", value: "0.03"}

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
