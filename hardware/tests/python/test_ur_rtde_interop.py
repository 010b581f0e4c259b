"""Interop: SDU's ur_rtde (PyPI `ur-rtde`), code nobody here wrote, as a client of hvs's UR
controller emulator.

Run by run.sh, which starts the emulator (`cargo run -p hvs-hardware --example ur_emulator`)
with RTDE on 127.0.0.1:30004 (ur_rtde's Python interfaces take no port) and tells this script
the secondary interface's port and the control program's file:

    HVS_SECONDARY_PORT=P HVS_PROGRAM_FILE=F HVS_SERIES=e-series|cb3 python test_ur_rtde_interop.py

What it checks:
- RTDEReceiveInterface connects (its 57/58-variable recipe, its rate) and reads actual_q,
  actual_qd, robot_mode, safety_mode, runtime_state and the timestamp;
- ScriptClient sends the hvs control program to the secondary interface;
- RTDEIOInterface(use_upper_range_registers=True) sets the program's input registers
  (sequence 42, mode 43, joint speeds 42..46), and the emulator acts on them: the arm moves,
  the program echoes the sequence in output_int_register_42 and its state in 43, which a
  second (upper-range) RTDEReceiveInterface reads;
- mode 0 stops the arm; going silent trips the program's RTDE watchdog;
- DashboardClient (port HVS_DASHBOARD_PORT) reads the PolyScope version, robot mode, safety
  status and (e-Series) Remote Control, powers the arm off, on and releases its brakes (robot
  mode POWER_OFF, IDLE, RUNNING as a controller goes through them), closes the safety pop-up
  and unlocks a protective stop.
"""

import os
import sys
import threading
import time

import dashboard_client
import rtde_io
import rtde_receive
import script_client

HOST = "127.0.0.1"
SERIES = os.environ.get("HVS_SERIES", "e-series")
SECONDARY_PORT = int(os.environ.get("HVS_SECONDARY_PORT", "30002"))
DASHBOARD_PORT = int(os.environ.get("HVS_DASHBOARD_PORT", "29999"))
PROGRAM_FILE = os.environ.get("HVS_PROGRAM_FILE", "")

# The hvs register map (hardware/README.md).
SEQUENCE, MODE = 42, 43
FIRST_SPEED = 42
ECHO, STATE = 42, 43
STATE_STOPPED, STATE_SPEEDJ = 1, 2
RUNNING, NORMAL, PLAYING, STOPPED = 7, 1, 2, 1


def wait_for(what, condition, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.005)
    raise AssertionError(f"timed out waiting for {what}")


class Feeder:
    """Keeps the watchdog fed: writes the sequence register at 50 Hz until stopped."""

    def __init__(self, io):
        self.io = io
        self.sequence = 0
        self.last_write = time.monotonic()
        self.running = True
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        while self.running:
            with self.lock:
                self.sequence += 1
                self.io.setInputIntRegister(SEQUENCE, self.sequence)
                self.last_write = time.monotonic()
            time.sleep(0.02)

    def stop(self):
        self.running = False
        self.thread.join()


def test_interop():
    receive = rtde_receive.RTDEReceiveInterface(HOST)
    assert receive.isConnected()
    q0 = receive.getActualQ()
    assert len(q0) == 6, q0
    assert receive.getRobotMode() == RUNNING, receive.getRobotMode()
    assert receive.getSafetyMode() == NORMAL, receive.getSafetyMode()
    assert not receive.isProtectiveStopped() and not receive.isEmergencyStopped()
    t0 = receive.getTimestamp()
    time.sleep(0.1)
    assert receive.getTimestamp() > t0, "the controller clock does not run"
    print(f"receive: q={q0} robot_mode={receive.getRobotMode()} "
          f"safety_mode={receive.getSafetyMode()} timestamp={receive.getTimestamp():.3f}")

    io = rtde_io.RTDEIOInterface(HOST, False, True)
    assert io.isConnected()
    # Stop, zero speeds, then the program: its watchdog needs the sequence fed from the start.
    assert io.setInputIntRegister(MODE, 0)
    for j in range(5):
        assert io.setInputDoubleRegister(FIRST_SPEED + j, 0.0)
    feeder = Feeder(io)

    with open(PROGRAM_FILE) as f:
        program = f.read()
    assert program.startswith("def hvs_speedj():"), program[:40]
    sender = script_client.ScriptClient(HOST, 5 if SERIES == "e-series" else 3, 11, SECONDARY_PORT)
    sender.connect()
    assert sender.sendScriptCommand(program)
    sender.disconnect()
    wait_for("the program to run", lambda: receive.getRuntimeState() == PLAYING)

    upper = rtde_receive.RTDEReceiveInterface(HOST, -1.0, [], False, True)
    wait_for("the program's state register", lambda: upper.getOutputIntRegister(STATE) == STATE_STOPPED)

    # speedj through ur_rtde's IO interface: joint 1 at 0.25 rad/s, joint 5 at -0.1 rad/s.
    with feeder.lock:
        assert io.setInputDoubleRegister(FIRST_SPEED + 0, 0.25)
        assert io.setInputDoubleRegister(FIRST_SPEED + 4, -0.1)
        assert io.setInputIntRegister(MODE, 1)
    qd = wait_for("joint 1 at 0.25 rad/s",
                  lambda: (lambda v: v if abs(v[0] - 0.25) < 1e-6 else None)(receive.getActualQd()))
    assert abs(qd[4] + 0.1) < 1e-6, qd
    wait_for("state speedj", lambda: upper.getOutputIntRegister(STATE) == STATE_SPEEDJ)
    with feeder.lock:
        sent = feeder.sequence
    echoed = wait_for("the sequence echo", lambda: (lambda e: e if e >= sent else None)(upper.getOutputIntRegister(ECHO)))
    time.sleep(0.3)
    q1 = receive.getActualQ()
    assert q1[0] > q0[0] + 0.05, (q0, q1)
    print(f"speedj: actual_qd={qd} joint 1 moved {q1[0] - q0[0]:.3f} rad; "
          f"sequence {sent} echoed as {echoed}")

    # Mode 0: stopj.
    with feeder.lock:
        assert io.setInputIntRegister(MODE, 0)
    wait_for("the arm to stop", lambda: all(v == 0.0 for v in receive.getActualQd()))
    wait_for("state stopped", lambda: upper.getOutputIntRegister(STATE) == STATE_STOPPED)
    print("mode 0: the arm stopped")

    # Moving again, then silence: the watchdog stops the program and the arm.
    with feeder.lock:
        assert io.setInputIntRegister(MODE, 1)
    wait_for("joint 1 moving again", lambda: receive.getActualQd()[0] > 0.2)
    feeder.stop()
    silent_at = feeder.last_write
    wait_for("the watchdog to stop the program", lambda: receive.getRuntimeState() == STOPPED)
    fired = time.monotonic() - silent_at
    wait_for("the arm to stop after the watchdog", lambda: all(v == 0.0 for v in receive.getActualQd()))
    stopped = time.monotonic() - silent_at
    print(f"watchdog: program stopped {fired * 1e3:.0f} ms and arm at rest {stopped * 1e3:.0f} ms "
          f"after the last update (watchdog 100 ms)")
    assert fired < 1.0, fired

    for client in (receive, upper, io):
        client.disconnect()


def test_dashboard():
    d = dashboard_client.DashboardClient(HOST, DASHBOARD_PORT)
    d.connect()
    assert d.isConnected()
    version = d.polyscopeVersion()
    major = "5" if SERIES == "e-series" else "3"
    assert version.startswith(f"{major}."), version  # ur_rtde parses "URSoftware 5.11.6.108249 (...)"
    assert d.robotmode() == "Robotmode: RUNNING", d.robotmode()
    assert d.safetystatus() == "Safetystatus: NORMAL", d.safetystatus()
    if SERIES == "e-series":
        assert d.isInRemoteControl() is True
    d.powerOff()
    wait_for("power off", lambda: d.robotmode() == "Robotmode: POWER_OFF")
    d.powerOn()
    wait_for("idle after power on", lambda: d.robotmode() == "Robotmode: IDLE", timeout=5.0)
    d.brakeRelease()
    wait_for("running after brake release", lambda: d.robotmode() == "Robotmode: RUNNING", timeout=5.0)
    d.closeSafetyPopup()
    d.unlockProtectiveStop()
    assert d.safetystatus() == "Safetystatus: NORMAL", d.safetystatus()
    state = d.programState()
    assert state.startswith(("STOPPED", "PLAYING")), state
    print(f"  dashboard: {version}; {state}")
    d.disconnect()


def main():
    tests = [test_interop, test_dashboard]
    passed = failed = 0
    for test in tests:
        try:
            test()
            passed += 1
            print(f"{test.__name__}: ok")
        except Exception as e:  # report and count, then go on
            failed += 1
            print(f"{test.__name__}: FAILED: {type(e).__name__}: {e}")
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
