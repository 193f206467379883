# Calibration targets for `calibrate` (format livestock_perception/calibration_targets,
# version 1): what stands in front of the camera, and where, in the camera's optical
# frame (origin at the optical centre; x right, y down, z forward; metres). This is the
# truth the range correction is fitted against: measure it on the real set-up (tape or a
# laser distance meter from the lens' front, plus the optical centre's offset from the
# camera's datasheet).
#
# This file describes the simulator's calibration scene (`scene.layout: calibration`,
# bags/calibration.mcap) seen from the default camera: optical centre 1.2 m above the
# floor, looking level across the barn. Spheres of radius 0.15 m hang with their centres
# 1.35 m high; 0.3 m cubes stand on the floor, square to the camera. Each object's near
# side is 1.5, 2.0, 2.5 or 3.0 m ahead along the optical axis. From this camera the cubes
# at 1.5 and 2.0 m are below the 45-degree vertical field of view (their tops are at
# 0.3 m) and the one at 2.5 m shows only its upper third: calibrate reports them as not
# found and fits from the others.
#
# kind sphere: center_m, radius_m. The near side is measured (range |c| - r along the
#   ray through the centre).
# kind cube: center_m, side_m, optional rotation_deg [roll, pitch, yaw] of its axes in
#   the optical frame (default square to the camera). The face turned most toward the
#   camera is measured, as a plane.
format: livestock_perception/calibration_targets
version: 1
frame_id: camera_optical_frame
targets:
  - name: sphere_1.5m
    kind: sphere
    center_m: [-0.9, -0.15, 1.65]
    radius_m: 0.15
  - name: sphere_2.0m
    kind: sphere
    center_m: [-0.3, -0.15, 2.15]
    radius_m: 0.15
  - name: sphere_2.5m
    kind: sphere
    center_m: [0.3, -0.15, 2.65]
    radius_m: 0.15
  - name: sphere_3.0m
    kind: sphere
    center_m: [0.9, -0.15, 3.15]
    radius_m: 0.15
  - name: cube_1.5m
    kind: cube
    center_m: [0.9, 1.05, 1.65]
    side_m: 0.3
  - name: cube_2.0m
    kind: cube
    center_m: [0.3, 1.05, 2.15]
    side_m: 0.3
  - name: cube_2.5m
    kind: cube
    center_m: [-0.3, 1.05, 2.65]
    side_m: 0.3
  - name: cube_3.0m
    kind: cube
    center_m: [-0.9, 1.05, 3.15]
    side_m: 0.3
