#!/usr/bin/env python3
"""A real ROS 2 peer (rclpy with rmw_fastrtps_cpp, Jazzy wheels from PyPI) against our nodes.

1. Camera: rclpy subscribes (reliable) to /barn/camera/points while `camera_driver
   frames:=20` runs on DDS; it must receive all 20 frames (the camera waits for its
   reader), each byte-exact to the offline run of the same parameters but for the
   header stamp (wall clock on DDS, fixed offline), and decode as a 176 x 132 cloud.
2. Filter: rclpy publishes the offline camera's first frame (its exact CDR bytes) on
   /barn/camera/points; our filter processes it, and what rclpy receives on
   /barn/points_filtered equals, byte for byte, the offline filter's output for it.
3. Parameters: rclpy's service clients list, get, set and describe the filter's
   parameters (description, type, ranges), and a value out of range or of the wrong
   type is refused with a reason.

Fast DDS with its default 208 KiB socket buffer loses most camera clouds (279 KB); the
cloud checks run with the shipped profile launch_configs/fastdds_big_buffers.xml (set
here before rclpy starts), which needs net.core.rmem_max >= 4194304 (set here if root).
Describe requests ask for a few names at a time (see the README on service reply sizes).

Each check runs our binaries on its own ROS_DOMAIN_ID with bounded waits.
Usage: rclpy_peer.py BIN_DIR   (the folder holding camera_driver and filter)
Prints PASS/FAIL per check and 'N passed, M failed'; exits non-zero on a failure.
"""
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
PROFILE = os.path.join(HERE, "..", "..", "launch_configs", "fastdds_big_buffers.xml")
os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = os.path.abspath(PROFILE)
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.path.abspath(PROFILE)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import (  # noqa: E402
    DescribeParameters, GetParameters, ListParameters, SetParameters)
from mcap.reader import make_reader  # noqa: E402

RESULTS = []
FRAMES = 20
RATE = "10.0"


def check(name, ok, detail=""):
    RESULTS.append(bool(ok))
    print(("PASS" if ok else "FAIL") + f": {name}" + (f" ({detail})" if detail else ""), flush=True)


def start(bin_dir, exe, domain, *args):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen([os.path.join(bin_dir, exe), *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def stop(proc):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.stderr.read() if proc.stderr else ""


def run(bin_dir, exe, *args):
    out = subprocess.run([os.path.join(bin_dir, exe), *args], capture_output=True, text=True,
                         timeout=120)
    if out.returncode != 0:
        raise RuntimeError(f"{exe} {' '.join(args)}: {out.stderr.strip()[-400:]}")


def bag_payloads(path, topic):
    with open(path, "rb") as f:
        return [m.data for _s, _c, m in make_reader(f).iter_messages(topics=[topic])]


class Peer:
    """An rclpy node on its own context and domain."""

    def __init__(self, domain):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("rclpy_peer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done, limit):
        deadline = time.monotonic() + limit
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def call(self, srv_type, name, request, limit=10.0):
        client = self.node.create_client(srv_type, name)
        if not self.spin_until(client.service_is_ready, limit):
            return None
        future = client.call_async(request)
        self.spin_until(future.done, limit)
        return future.result() if future.done() else None

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def cloud_qos(reliable, depth):
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)


def without_stamp(payload):
    # 4-byte encapsulation header, then header.stamp (8 bytes).
    return payload[:4] + payload[12:]


def camera_check(bin_dir, domain, work):
    offline_bag = os.path.join(work, "camera.mcap")
    run(bin_dir, "camera_driver", "--output", offline_bag, "--ros-args",
        "-p", f"frames:={FRAMES}", "-p", f"rate_hz:={RATE}")
    offline = bag_payloads(offline_bag, "/barn/camera/points")
    peer = Peer(domain)
    got = []
    peer.node.create_subscription(PointCloud2, "/barn/camera/points", got.append,
                                  cloud_qos(True, 64), raw=True)
    driver = start(bin_dir, "camera_driver", domain, "--ros-args",
                   "-p", f"frames:={FRAMES}", "-p", f"rate_hz:={RATE}")
    try:
        peer.spin_until(lambda: len(got) >= FRAMES or driver.poll() is not None, 60)
        peer.spin_until(lambda: len(got) >= FRAMES, 3)
    finally:
        log = stop(driver)
        peer.close()
    check(f"rclpy (reliable) receives all {FRAMES} frames of camera_driver frames:={FRAMES}",
          len(got) == FRAMES, f"{len(got)} received" + ("" if got else "; " + log.strip()[-300:]))
    same = [i for i, p in enumerate(got) if i < len(offline) and without_stamp(p) == without_stamp(offline[i])]
    check("each frame is byte-exact to the offline run's (header stamp aside)",
          len(offline) == FRAMES and got and len(same) == len(got),
          f"{len(same)} of {len(got)} equal, {len(got[0]) if got else 0} bytes each")
    if got:
        msg = deserialize_message(got[0], PointCloud2)
        names = [(f.name, f.offset, f.datatype) for f in msg.fields]
        check("rclpy decodes an organized 176 x 132 cloud, x y z float32 at 0 4 8",
              (msg.width, msg.height) == (176, 132) and names[:3] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
              and len(msg.data) == msg.row_step * msg.height,
              f"{msg.width}x{msg.height}, frame {msg.header.frame_id}")
    return offline_bag


def filter_check(bin_dir, domain, work, camera_bag):
    filtered_bag = os.path.join(work, "filtered.mcap")
    args = ["--ros-args", "-p", "chain:=[crop,voxel_grid]"]
    run(bin_dir, "filter", "--input", camera_bag, "--output", filtered_bag, *args)
    frame = bag_payloads(camera_bag, "/barn/camera/points")[0]
    expected = bag_payloads(filtered_bag, "/barn/points_filtered")[0]
    peer = Peer(domain)
    got = []
    peer.node.create_subscription(PointCloud2, "/barn/points_filtered", got.append,
                                  cloud_qos(True, 8), raw=True)
    pub = peer.node.create_publisher(PointCloud2, "/barn/camera/points", cloud_qos(True, 2))
    flt = start(bin_dir, "filter", domain, *args)
    try:
        deadline = time.monotonic() + 60
        while not got and time.monotonic() < deadline and flt.poll() is None:
            if pub.get_subscription_count() > 0:
                pub.publish(frame)
            peer.spin_until(lambda: bool(got), 1.0)
    finally:
        log = stop(flt)
        peer.close()
    check("our filter processes a cloud rclpy published", bool(got),
          "" if got else log.strip()[-300:])
    if got:
        check("rclpy receives the filter's cloud byte-exact to the offline filter's",
              got[0] == expected, f"{len(got[0])} bytes received, {len(expected)} expected")


def value(v):
    kinds = {ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_INTEGER: "integer_value",
             ParameterType.PARAMETER_STRING: "string_value", ParameterType.PARAMETER_BOOL: "bool_value",
             ParameterType.PARAMETER_STRING_ARRAY: "string_array_value"}
    return getattr(v, kinds[v.type]) if v.type in kinds else None


def set_one(peer, name, ptype, field, v):
    pv = ParameterValue(type=ptype)
    setattr(pv, field, v)
    req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    res = peer.call(SetParameters, "/barn/filter/set_parameters", req)
    return res.results[0] if res and res.results else None


def params_check(bin_dir, domain):
    peer = Peer(domain)
    flt = start(bin_dir, "filter", domain, "--ros-args", "-p", "crop.max_z:=3.0", "-p", "chain:=[crop]")
    try:
        listed = peer.call(ListParameters, "/barn/filter/list_parameters", ListParameters.Request(), 30)
        names = list(listed.result.names) if listed else []
        check("list: the filter's parameters", {"chain", "crop.max_z", "voxel_grid.leaf_size",
                                                 "wait_for_readers", "use_sim_time"} <= set(names),
              f"{len(names)} names")
        got = peer.call(GetParameters, "/barn/filter/get_parameters",
                        GetParameters.Request(names=["crop.max_z", "chain"]))
        vals = [value(v) for v in got.values] if got else []
        check("get: crop.max_z and chain as set on the command line",
              vals[:1] == [3.0] and len(vals) == 2 and list(vals[1]) == ["crop"], str(vals))
        ok = set_one(peer, "crop.max_z", ParameterType.PARAMETER_DOUBLE, "double_value", 2.5)
        again = peer.call(GetParameters, "/barn/filter/get_parameters",
                          GetParameters.Request(names=["crop.max_z"]))
        check("set: crop.max_z := 2.5 is taken, and get returns it",
              ok is not None and ok.successful and again and value(again.values[0]) == 2.5,
              ok.reason if ok else "no reply")
        desc = peer.call(DescribeParameters, "/barn/filter/describe_parameters",
                         DescribeParameters.Request(names=["voxel_grid.leaf_size", "statistical_outlier.mean_k"]))
        d = list(desc.descriptors) if desc else []
        leaf = d[0] if d else None
        mean_k = d[1] if len(d) > 1 else None
        check("describe: description, type, read-only flag of voxel_grid.leaf_size",
              leaf is not None and leaf.type == ParameterType.PARAMETER_DOUBLE and "voxel" in leaf.description
              and not leaf.read_only and "not implemented" not in leaf.description,
              repr(leaf.description) if leaf else "no reply")
        check("describe: ranges (FloatingPointRange, IntegerRange)",
              leaf is not None and len(leaf.floating_point_range) == 1 and leaf.floating_point_range[0].from_value > 0
              and mean_k is not None and mean_k.type == ParameterType.PARAMETER_INTEGER
              and len(mean_k.integer_range) == 1 and mean_k.integer_range[0].from_value == 1,
              f"leaf {list(leaf.floating_point_range) if leaf else None}, "
              f"mean_k {list(mean_k.integer_range) if mean_k else None}")
        bad = set_one(peer, "statistical_outlier.mean_k", ParameterType.PARAMETER_INTEGER, "integer_value", 0)
        check("set: a value outside the range is refused with a reason",
              bad is not None and not bad.successful and "mean_k" in bad.reason, bad.reason if bad else "no reply")
        wrong = set_one(peer, "crop.max_z", ParameterType.PARAMETER_STRING, "string_value", "high")
        check("set: a value of the wrong type is refused with a reason",
              wrong is not None and not wrong.successful and "double" in wrong.reason,
              wrong.reason if wrong else "no reply")
    finally:
        log = stop(flt)
        peer.close()
    if not all(RESULTS[-7:]):
        print(log.strip()[-600:])


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    bin_dir = sys.argv[1]
    try:
        with open("/proc/sys/net/core/rmem_max") as f:
            rmem = int(f.read())
        if rmem < 4194304 and os.geteuid() == 0:
            subprocess.run(["sysctl", "-qw", "net.core.rmem_max=4194304"], check=False)
    except OSError:
        pass
    with tempfile.TemporaryDirectory() as work:
        camera_bag = camera_check(bin_dir, 140, work)
        filter_check(bin_dir, 141, work, camera_bag)
    params_check(bin_dir, 142)
    passed = sum(RESULTS)
    print(f"{passed} passed, {len(RESULTS) - passed} failed")
    return 0 if passed == len(RESULTS) else 1


if __name__ == "__main__":
    sys.exit(main())
