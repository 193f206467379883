#!/usr/bin/env python3
"""Measures which cloud sizes an rclpy (Fast DDS) subscriber receives from camera_driver.

For each image size, rate and reliability, camera_driver publishes FRAMES frames on DDS
(it waits for the subscriber first, see wait_for_readers) and an rclpy subscriber counts
what arrives. Prints a Markdown table. Not a pass/fail check: a measurement, for the
README's "Large clouds and Fast DDS".

Usage: fastdds_limits.py BIN_DIR [--profile FILE] [--frames N] [--domain D]
  --profile FILE   a Fast DDS XML profile for the subscriber (default: none, Fast DDS's
                   defaults)
"""
import argparse
import os
import subprocess
import sys
import time

ap = argparse.ArgumentParser()
ap.add_argument("bin_dir")
ap.add_argument("--profile")
ap.add_argument("--frames", type=int, default=30)
ap.add_argument("--domain", type=int, default=143)
ap.add_argument("--sizes", default="64x48,128x96,176x132,320x240,640x480")
ap.add_argument("--rates", default="10,25")
ap.add_argument("--camera-args", default="", help="extra -p NAME:=VALUE for the camera, comma separated")
opts = ap.parse_args()
for var in ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
    if opts.profile:
        os.environ[var] = os.path.abspath(opts.profile)
    else:
        os.environ.pop(var, None)

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402


def measure(width, height, rate, reliable):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=opts.domain)
    node = rclpy.create_node("fastdds_limits", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got = []
    qos = QoSProfile(depth=64, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(PointCloud2, "/barn/camera/points", lambda m: got.append(len(m)), qos, raw=True)
    extra = []
    for a in filter(None, opts.camera_args.split(",")):
        extra += ["-p", a]
    cam = subprocess.Popen(
        [os.path.join(opts.bin_dir, "camera_driver"), "--ros-args", "-p", f"frames:={opts.frames}",
         "-p", f"rate_hz:={float(rate)}", "-p", f"width:={width}", "-p", f"height:={height}", *extra],
        env=dict(os.environ, ROS_DOMAIN_ID=str(opts.domain)),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60 + opts.frames / rate
    while cam.poll() is None and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    tail = time.monotonic() + 2.0
    while time.monotonic() < tail and len(got) < opts.frames:
        ex.spin_once(timeout_sec=0.02)
    if cam.poll() is None:
        cam.kill()
        cam.wait()
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return len(got), (got[0] if got else None)


def main():
    sizes = [tuple(int(v) for v in s.split("x")) for s in opts.sizes.split(",")]
    rates = [int(r) for r in opts.rates.split(",")]
    print(f"profile: {opts.profile or 'none (Fast DDS defaults)'}; {opts.frames} frames per cell")
    head = "| cloud | bytes |" + "".join(f" reliable {r} Hz | best effort {r} Hz |" for r in rates)
    print(head)
    print("|" + "---|" * (2 + 2 * len(rates)))
    for w, h in sizes:
        cells = []
        size = None
        for r in rates:
            for reliable in (True, False):
                n, b = measure(w, h, r, reliable)
                size = size or b
                cells.append(f"{n}/{opts.frames}")
        print(f"| {w} x {h} | {size or '?'} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    sys.exit(main())
