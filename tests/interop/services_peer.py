#!/usr/bin/env python3
"""What `ros2 param dump` and a late `ros2 topic echo` meet, checked with rclpy (Fast DDS).

1. Parameter services of every node binary (camera_driver, filter, segmenter, measurer):
   ListParameters, then GetParameters and DescribeParameters of every parameter at once
   (replies of 2 KB and more), 20 times each, every call waited for without a timeout
   (as `ros2 param dump` does; a watchdog fails the run if one never returns).
2. The reply-size sweep on camera_driver: GetParameters of the first 1, 2, ... all names;
   every reply must arrive and equal the value of each name asked alone. Prints the
   table (names, reply bytes, milliseconds).
3. A late transient-local subscriber: `bag play` publishes 30 std_msgs/String "0".."29"
   on a reliable, transient-local, keep-last-10 topic and stays up, quiet; an rclpy
   subscriber that joins 6.5 s later must receive at most 10, the newest ("29") last.

Fast DDS runs with the shipped profile launch_configs/fastdds_same_host.xml (UDP over
loopback only, set here before rclpy starts): our DDS layer cannot send a fragmented
reply that Fast DDS takes, and only over loopback does a reply of 64 KB fit one datagram
(the README's "Services and large replies").

Each check runs our binaries on its own ROS_DOMAIN_ID.
Usage: services_peer.py BIN_DIR
Prints PASS/FAIL per check and 'N passed, M failed'; exits non-zero on a failure.
"""
import os
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
PROFILE = os.path.abspath(os.path.join(HERE, "..", "..", "launch_configs", "fastdds_same_host.xml"))
os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = PROFILE
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = PROFILE
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters  # noqa: E402
from std_msgs.msg import String  # noqa: E402

RESULTS = []
NODES = [("camera_driver", "/barn/camera_driver"), ("filter", "/barn/filter"),
         ("segmenter", "/barn/segmenter"), ("measurer", "/barn/measurer")]
REPEAT = 20
WATCHDOG_S = 900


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


class Peer:
    """An rclpy node on its own context and domain."""

    def __init__(self, domain, name="services_peer"):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients = {}

    def spin_until(self, done, limit=None):
        deadline = None if limit is None else time.monotonic() + limit
        while not done() and (deadline is None or time.monotonic() < deadline):
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def client(self, srv_type, name):
        if name not in self.clients:
            c = self.node.create_client(srv_type, name)
            self.spin_until(c.service_is_ready)  # no timeout, as ros2 param does
            self.clients[name] = c
        return self.clients[name]

    def call(self, srv_type, name, request):
        """Calls and waits for the reply without a timeout; returns (reply, ms)."""
        client = self.client(srv_type, name)
        t = time.monotonic()
        future = client.call_async(request)
        self.spin_until(future.done)
        return future.result(), (time.monotonic() - t) * 1e3

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def reply_bytes(reply):
    return len(serialize_message(reply))


def value_of(v):
    return (v.type, v.bool_value, v.integer_value, v.double_value, v.string_value,
            list(v.byte_array_value), list(v.bool_array_value), list(v.integer_array_value),
            list(v.double_array_value), list(v.string_array_value))


def services_check(bin_dir, domain, exe, fqn):
    peer = Peer(domain)
    proc = start(bin_dir, exe, domain)
    try:
        listed, _ = peer.call(ListParameters, f"{fqn}/list_parameters", ListParameters.Request())
        names = list(listed.result.names)
        sizes, ok_get, ok_desc, worst = [], 0, 0, 0.0
        for _ in range(REPEAT):
            got, ms = peer.call(GetParameters, f"{fqn}/get_parameters", GetParameters.Request(names=names))
            ok_get += len(got.values) == len(names)
            sizes.append(reply_bytes(got))
            worst = max(worst, ms)
            desc, ms = peer.call(DescribeParameters, f"{fqn}/describe_parameters",
                                 DescribeParameters.Request(names=names))
            ok_desc += [d.name for d in desc.descriptors] == names
            sizes.append(reply_bytes(desc))
            worst = max(worst, ms)
            again, _ = peer.call(ListParameters, f"{fqn}/list_parameters", ListParameters.Request())
            ok_get += 0 if list(again.result.names) == names else -1
    finally:
        log = stop(proc)
        peer.close()
    check(f"{exe}: list, get and describe of all {len(names)} parameters at once, {REPEAT} times",
          len(names) > 5 and ok_get == REPEAT and ok_desc == REPEAT,
          f"get {ok_get}/{REPEAT}, describe {ok_desc}/{REPEAT}, replies {min(sizes)}-{max(sizes)} B, "
          f"slowest {worst:.0f} ms")
    check(f"{exe}: the node gave up no reply", "not acknowledged" not in log,
          log.strip()[-300:] if "not acknowledged" in log else "")
    return max(sizes)


def sweep_check(bin_dir, domain):
    peer = Peer(domain)
    proc = start(bin_dir, "camera_driver", domain)
    fqn = "/barn/camera_driver"
    rows = []
    try:
        listed, _ = peer.call(ListParameters, f"{fqn}/list_parameters", ListParameters.Request())
        names = list(listed.result.names)
        alone = {}
        for n in names:
            got, _ = peer.call(GetParameters, f"{fqn}/get_parameters", GetParameters.Request(names=[n]))
            alone[n] = value_of(got.values[0])
        for k in range(1, len(names) + 1):
            got, ms = peer.call(GetParameters, f"{fqn}/get_parameters", GetParameters.Request(names=names[:k]))
            same = [value_of(v) for v in got.values] == [alone[n] for n in names[:k]]
            rows.append((k, reply_bytes(got), ms, same))
    finally:
        stop(proc)
        peer.close()
    print("\n| names | reply bytes (CDR) | ms | values as asked alone |\n|---:|---:|---:|---|")
    for k, b, ms, same in rows:
        print(f"| {k} | {b} | {ms:.1f} | {'yes' if same else 'NO'} |")
    print()
    check(f"sweep: GetParameters of 1..{len(rows)} names of camera_driver, every reply arrives and is right",
          rows and all(r[3] for r in rows), f"largest reply {max(r[1] for r in rows)} B")


def late_joiner_check(bin_dir, domain, work):
    from mcap_ros2.writer import Writer
    path = os.path.join(work, "late.mcap")
    sent, depth = 30, 10
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/msg/String", "string data")
        t0 = 1_000_000_000
        for i in range(sent):
            w.write_message("/late/numbers", schema, {"data": str(i)}, t0 + i * 50_000_000)
        # A later message on another topic keeps the player (and the numbers' writer) up.
        w.write_message("/late/end", schema, {"data": "end"}, t0 + 12_000_000_000)
        w.finish()
    player = start(bin_dir, "bag", domain, "play", path)
    # The writer cuts its history back to the depth in a cache cleaning every 4 s.
    time.sleep(6.5)
    peer = Peer(domain, "late_joiner")
    got = []
    qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    peer.node.create_subscription(String, "/late/numbers", lambda m: got.append(m.data), qos)
    try:
        peer.spin_until(lambda: bool(got), 4.0)
        peer.spin_until(lambda: False, 1.0)
        alive = player.poll() is None
    finally:
        log = stop(player)
        peer.close()
    check(f"late transient-local subscriber: at most {depth} of {sent}, the newest last",
          alive and 0 < len(got) <= depth and got[-1] == str(sent - 1)
          and got == [str(i) for i in range(sent - len(got), sent)],
          f"received {got}" + ("" if alive else "; bag play ended early: " + log.strip()[-200:]))


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    bin_dir = sys.argv[1]

    def watchdog(_sig, _frame):
        print(f"FAIL: a service call did not return within {WATCHDOG_S} s", flush=True)
        os._exit(1)

    signal.signal(signal.SIGALRM, watchdog)
    signal.alarm(WATCHDOG_S)
    largest = 0
    for i, (exe, fqn) in enumerate(NODES):
        largest = max(largest, services_check(bin_dir, 144 + i % 2, exe, fqn))
    check("some replies are of 2 KB and more", largest >= 2048, f"largest {largest} B")
    sweep_check(bin_dir, 146)
    with tempfile.TemporaryDirectory() as work:
        late_joiner_check(bin_dir, 147, work)
    passed = sum(RESULTS)
    print(f"{passed} passed, {len(RESULTS) - passed} failed")
    return 0 if passed == len(RESULTS) else 1


if __name__ == "__main__":
    sys.exit(main())
