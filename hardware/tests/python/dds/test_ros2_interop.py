"""Interop of hvs's ROS 2 drivers with Eclipse Cyclone DDS (PyPI `cyclonedds`), on 127.0.0.1.

The peer here is written from the ROS 2 message definitions (Jazzy's .msg files: the DDS type
`pkg::msg::dds_::Name_`, topic `rt/name`, XCDR1), not from hvs's code. It drives hvs's
`ros2_peer` example (HVS_ROS2_PEER, the binary) and checks:

- base: it publishes nav_msgs/Odometry on `odom` at 50 Hz; every odometry hvs prints is one it
  sent (pose, yaw from the quaternion, rates, stamp); every command hvs says it sent arrives on
  `cmd_vel` as a geometry_msgs/Twist with those values and nothing else; when it stops the
  odometry, hvs reports it stale and a zero Twist arrives within the stale age (0.2 s) plus one
  loop period, and no moving Twist after it.
- camera: sensor_msgs/Image in mono8, rgb8, bgr8, yuv422 (UYVY) and yuv422_yuy2 (YUYV) decodes
  to the grey computed here (the Y bytes; BT.601 luma within 1 for colour); malformed messages
  (step too small, data length, unknown encoding, odd 4:2:2 width, wrong size, a truncated
  sample of another layout) each give one clear error and the driver reads on.

Run by run.sh; prints `N passed, N failed`.
"""

import os
import queue
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

PEER = os.environ["HVS_ROS2_PEER"]
DOMAIN = int(os.environ.get("HVS_ROS2_DOMAIN", "77"))

# Cyclone's trace of discovery, for debugging: HVS_CDDS_TRACE=FILE.
TRACE = (
    f"<Tracing><Verbosity>fine</Verbosity><OutputFile>{os.environ['HVS_CDDS_TRACE']}</OutputFile></Tracing>"
    if os.environ.get("HVS_CDDS_TRACE")
    else ""
)
# Loopback only: one interface, no multicast, discovery by unicast to 127.0.0.1's well-known
# ports.
LOOPBACK = f"""<CycloneDDS><Domain id="{DOMAIN}">
<General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
<AllowMulticast>false</AllowMulticast></General>
<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery>
{TRACE}</Domain></CycloneDDS>"""


# --- The messages, field by field as their .msg files. ---
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: t.uint32 = 0
    width: t.uint32 = 0
    encoding: str = ""
    is_bigendian: t.uint8 = 0
    step: t.uint32 = 0
    data: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
class TruncatedImage(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    """The header alone: what hvs receives is a sample that ends early."""

    header: Header = field(default_factory=Header)


def qos(reliable, depth=10):
    return Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)) if reliable else Policy.Reliability.BestEffort,
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


passed, failed = 0, 0


def check(ok, what):
    global passed, failed
    if ok:
        passed += 1
        print(f"ok: {what}")
    else:
        failed += 1
        print(f"FAILED: {what}")


class Peer:
    """hvs's ros2_peer, its stdout lines in a queue."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([PEER, *args], stdout=subprocess.PIPE, text=True)
        self.lines = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def line(self, timeout):
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            return None

    def wait(self):
        try:
            return self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


def yaw_quaternion(yaw):
    import math

    return Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def test_base(participant):
    odom_topic = Topic(participant, "rt/odom", Odometry)
    cmd_topic = Topic(participant, "rt/cmd_vel", Twist)
    writer = DataWriter(participant, odom_topic, qos(True))
    reader = DataReader(participant, cmd_topic, qos(True, depth=1000))

    published = {}  # stamp (ns) -> (x, y, yaw, v, omega)
    stop_odom = threading.Event()
    stopped_at = []

    def odometry():
        k = 0
        while not stop_odom.is_set():
            stamp_ns = 1_700_000_000 * 10**9 + k * 20_000_000
            x, y, yaw = 1.0 + 0.001 * k, -0.5 + 0.0005 * k, 0.3 + 0.002 * k
            v, w = 0.2 + 0.001 * k, -0.05
            msg = Odometry(
                header=Header(Time(stamp_ns // 10**9, stamp_ns % 10**9), "odom"),
                child_frame_id="base_link",
                pose=PoseWithCovariance(Pose(Point(x, y, 0.0), yaw_quaternion(yaw))),
                twist=TwistWithCovariance(Twist(Vector3(v, 0.0, 0.0), Vector3(0.0, 0.0, w))),
            )
            published[stamp_ns] = (x, y, yaw, v, w)
            writer.write(msg)
            k += 1
            time.sleep(0.02)
        stopped_at.append(time.time())

    thread = threading.Thread(target=odometry, daemon=True)
    thread.start()
    peer = Peer("base", str(DOMAIN))

    received = []  # (time, Twist)
    lines = []
    sent = 0
    deadline = time.time() + 40
    while time.time() < deadline:
        received += [(time.time(), s) for s in reader.take(N=100) if isinstance(s, Twist)]
        line = peer.line(0.005)
        if line is None:
            if peer.proc.poll() is not None and peer.lines.empty():
                break
            continue
        lines.append((time.time(), line))
        if line.startswith("sent "):
            sent += 1
            if sent == 20:
                stop_odom.set()
        if line == "done":
            break
    time.sleep(0.2)
    received += [(time.time(), s) for s in reader.take(N=1000) if isinstance(s, Twist)]
    code = peer.wait()
    stop_odom.set()
    thread.join()

    check(code == 0, f"base: ros2_peer exited {code}")
    odoms = [l.split() for _, l in lines if l.startswith("odom ")]
    matched = 0
    for o in odoms:
        stamp_ns = round(float(o[1]) * 1e9 / 1e6) * 10**6  # printed to 1 ns, stamps on 20 ms
        want = published.get(stamp_ns)
        got = tuple(float(x) for x in o[2:7])
        if want is not None and all(abs(a - b) < 1e-9 for a, b in zip(want, got)):
            matched += 1
        else:
            print(f"  odometry {o} not among those published (nearest {want})")
    check(len(odoms) >= 20 and matched == len(odoms), f"base: {matched} of {len(odoms)} odometry readings are ones sent")

    sends = [l.split() for _, l in lines if l.startswith("sent ")]
    moving = [(at, s) for at, s in received if (s.linear.x, s.angular.z) != (0.0, 0.0)]
    values = [(s.linear.x, s.angular.z) for _, s in moving]
    expected = [(float(s[2]), float(s[3])) for s in sends]
    check(len(expected) >= 20 and values == expected, f"base: the {len(expected)} commands arrived as Twists in order, exactly")
    if values != expected:
        print(f"  sent {expected}\n  received {values}")
    extra = [s for _, s in received if (s.linear.y, s.linear.z, s.angular.x, s.angular.y) != (0.0, 0.0, 0.0, 0.0)]
    check(not extra, "base: linear.y, linear.z, angular.x, angular.y are zero in every Twist")
    latencies = sorted((at - float(s[4])) * 1e3 for (at, _), s in zip(moving, sends))
    if latencies:
        print(f"  cmd_vel latency (hvs publish -> cyclonedds take, polled every 5 ms): median "
              f"{statistics.median(latencies):.2f} ms, max {latencies[-1]:.2f} ms over {len(latencies)}")

    stale = [(at, l) for at, l in lines if l.startswith("stale ")]
    check(len(stale) == 1 and "odometry is stale" in stale[0][1], f"base: hvs reported the odometry stale: {stale}")
    last = [l for _, l in lines if l.startswith("last ")]
    check(last == ["last 0e0 0e0"], f"base: the driver's last command is zero: {last}")
    if stopped_at and stale:
        zeros = [at for at, s in received if (s.linear.x, s.angular.z) == (0.0, 0.0) and at > stopped_at[0]]
        after = zeros[0] - stopped_at[0] if zeros else None
        print(f"  odometry stopped -> zero Twist received: {after and after * 1e3:.1f} ms")
        check(after is not None and after < 0.2 + 0.15, "base: a zero Twist within 0.35 s of the last odometry")
        late_moving = [s for at, s in moving if zeros and at > zeros[0]]
        check(not late_moving, "base: no moving Twist after the zero")
        check(len(zeros) <= 4, f"base: a stale base is not flooded with zeros ({len(zeros)} in 0.5 s)")
        if len(zeros) > 4:
            print(f"  zeros at {[round((z - stopped_at[0]) * 1e3) for z in zeros]} ms")
    else:
        check(False, "base: odometry stopped and stale reported")


# --- Images. ---
W, H = 8, 6


def luma(r, g, b):
    return 0.299 * r + 0.587 * g + 0.114 * b


def rgb_pixels():
    return [((x * 37 + y * 5) % 256, (y * 91 + x) % 256, ((x + 3 * y) * 13) % 256) for y in range(H) for x in range(W)]


def image(encoding, stamp, width=W, height=H, step=None, data=None):
    return Image(Header(Time(stamp, 0), "camera"), height, width, encoding, 0, step if step is not None else 0, data or [])


def cases():
    """(name, message, expected grey or None, tolerance, expected error words or None)."""
    px = rgb_pixels()
    grey_float = [luma(*p) for p in px]
    mono = [(x * 29 + y * 7) % 256 for y in range(H) for x in range(W)]
    out = []
    out.append(("mono8", image("mono8", 1, step=W, data=mono), mono, 0, None))
    # A padded step: 3 bytes of padding a row.
    padded = []
    for y in range(H):
        padded += mono[y * W:(y + 1) * W] + [255, 254, 253]
    out.append(("mono8 padded", image("mono8", 2, step=W + 3, data=padded), mono, 0, None))
    out.append(("rgb8", image("rgb8", 3, step=3 * W, data=[c for p in px for c in p]), grey_float, 1, None))
    out.append(("bgr8", image("bgr8", 4, step=3 * W, data=[c for p in px for c in reversed(p)]), grey_float, 1, None))
    # 4:2:2: chroma bytes set to values that must not leak into grey.
    ys = [(x * 31 + y * 11 + 16) % 256 for y in range(H) for x in range(W)]
    uyvy, yuyv = [], []
    for i in range(0, W * H, 2):
        uyvy += [200, ys[i], 60, ys[i + 1]]
        yuyv += [ys[i], 200, ys[i + 1], 60]
    out.append(("yuv422 (UYVY)", image("yuv422", 5, step=2 * W, data=uyvy), ys, 0, None))
    out.append(("yuv422_yuy2 (YUYV)", image("yuv422_yuy2", 6, step=2 * W, data=yuyv), ys, 0, None))
    out.append(("step too small", image("mono8", 7, step=W - 1, data=mono[: (W - 1) * H]), None, 0, ["row step of at least 8 bytes", "got 7"]))
    out.append(("data too short", image("mono8", 8, step=W, data=mono[:-1]), None, 0, ["47 bytes", "48"]))
    out.append(("unknown encoding", image("bayer_rggb8", 9, step=W, data=mono), None, 0, ["bayer_rggb8"]))
    out.append(("odd 4:2:2 width", image("yuv422", 10, width=7, step=14, data=[0] * 14 * H), None, 0, ["even width"]))
    out.append(("wrong size", image("mono8", 11, width=4, height=4, step=4, data=[0] * 16), None, 0, ["4x4", f"{W}x{H}"]))
    return out


def test_camera(participant):
    topic = Topic(participant, "rt/image_raw", Image)
    writer = DataWriter(participant, topic, qos(True, depth=1))
    other = DomainParticipant(DOMAIN)
    truncated_writer = DataWriter(other, Topic(other, "rt/image_raw", TruncatedImage), qos(True, depth=1))
    peer = Peer("camera", str(DOMAIN), str(W), str(H))
    if peer.line(20) != "ready":
        check(False, "camera: ros2_peer started")
        peer.proc.kill()
        return

    def answer(send):
        """Sends until hvs prints a frame or an error line (discovery takes a moment)."""
        for _ in range(100):
            send()
            line = peer.line(0.1)
            if line is not None:
                return line
        return None

    all_cases = cases()
    all_cases.insert(6, ("truncated sample", None, None, 0, ["cannot decode"]))
    for i, (name, msg, grey, tol, words) in enumerate(all_cases):
        send = (lambda: truncated_writer.write(TruncatedImage(Header(Time(12, 0), "camera")))) if msg is None else (lambda m=msg: writer.write(m))
        if i == 0 or msg is None:
            line = answer(send)  # the first on a writer waits for discovery
        else:
            send()  # reliable: once
            line = peer.line(5)
        if line is None:
            check(False, f"camera: {name}: no answer")
            continue
        if grey is not None:
            ok = line.startswith("frame ")
            if ok:
                got = bytes.fromhex(line.split()[2])
                ok = len(got) == W * H and all(abs(g - e) <= tol + 1e-9 for g, e in zip(got, grey))
                # Exact where the expected value is not near a rounding boundary.
                if tol:
                    exact = sum(1 for g, e in zip(got, grey) if g == round(e))
                    print(f"  {name}: {exact} of {W * H} pixels equal round(BT.601 luma), the rest within 1")
            check(ok, f"camera: {name} decodes to the expected grey ({line[:60]})")
        else:
            ok = line.startswith("error ") and all(w in line for w in words)
            check(ok, f"camera: {name} is an error naming {words}: {line}")
        # Drain repeats of the same message (a reliable writer may deliver a resend too).
        while (extra := peer.line(0.3)) is not None:
            if not (extra == line or extra.startswith("frame ") and line.startswith("frame ")):
                print(f"  (after {name}: {extra[:80]})")
    line = answer(lambda: writer.write(image("mono8", 9999, step=W, data=[0] * (W * H))))
    check(line is not None and line.startswith("frame 9999"), "camera: the driver still reads after the malformed ones")
    code = peer.wait()
    check(code == 0, f"camera: ros2_peer exited {code}")


def main():
    import importlib.metadata

    print(f"cyclonedds {importlib.metadata.version('cyclonedds')}, domain {DOMAIN}, loopback")
    domain = Domain(DOMAIN, LOOPBACK)
    participant = DomainParticipant(DOMAIN)
    test_base(participant)
    test_camera(participant)
    del domain
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
