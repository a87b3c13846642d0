"""djitellopy (from PyPI) against `navrl fake-tello`: connect, battery, takeoff, video
(decoded by PyAV), a turn, land. Run by .ci/run after `cargo test`:

    python tests/djitellopy_check.py target/debug/navrl

djitellopy binds its local command port (8889) itself and sends to the same port number on
the drone, so the emulator listens on another port and the script points djitellopy at it.
Everything stays on 127.0.0.1.
"""

import os
import signal
import socket
import subprocess
import sys
import time

from djitellopy import Tello


_NEXT = [os.getpid() * 97 % 12000]


def free_port():
    """A free loopback port below the ephemeral range (32768-60999), so that no socket bound
    to port 0 meanwhile (the emulator's, djitellopy's) can take it; distinct on every call."""
    for _ in range(12000):
        port = 20000 + _NEXT[0] % 12000
        _NEXT[0] += 1
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
            return port
        except OSError:
            continue
        finally:
            s.close()
    raise RuntimeError("no free loopback port in 20000..32000")


def main():
    navrl = sys.argv[1] if len(sys.argv) > 1 else "target/debug/navrl"
    emulator, control, state, video = (free_port() for _ in range(4))
    proc = subprocess.Popen(
        [navrl, "fake-tello", "--env", "condo", "--port", str(emulator),
         "--state-to", f"127.0.0.1:{state}", "--video-to", f"127.0.0.1:{video}",
         "--video-size", "960x720", "--fps", "15"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        assert "listening" in line, f"the emulator did not start: {line!r}"
        Tello.CONTROL_UDP_PORT = control
        Tello.STATE_UDP_PORT = state
        tello = Tello(host="127.0.0.1", vs_udp=video)
        tello.address = ("127.0.0.1", emulator)
        tello.connect()
        battery = tello.get_battery()
        assert 0 < battery <= 100, battery
        tello.takeoff()
        height = tello.get_height()
        assert height > 0, height
        tello.streamon()
        reader = tello.get_frame_read()
        deadline = time.time() + 20
        while reader.frame.shape != (720, 960, 3) and time.time() < deadline:
            time.sleep(0.1)
        frame = reader.frame
        assert frame.shape == (720, 960, 3), frame.shape
        assert frame.mean() > 10, "a decoded frame is not black"
        tello.rotate_clockwise(45)
        tello.land()
        tello.streamoff()
        reader.stop()
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
    for cmd in ["< command", "< takeoff", "< streamon", "< cw 45", "< land"]:
        assert cmd in out, f"the emulator never got {cmd!r}:\n{out}"
    print(f"djitellopy check passed: battery {battery}%, height {height} cm, "
          f"frame {frame.shape[1]}x{frame.shape[0]} decoded by PyAV")


if __name__ == "__main__":
    main()
