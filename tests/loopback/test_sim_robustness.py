"""Bad input is counted and dropped; signing is enforced; the process exits cleanly on signals."""

from __future__ import annotations

import hashlib
import random
import signal
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

pytestmark = pytest.mark.loopback

GUIDED = 4


def _garbage_frames(codec: mav.MAVLink) -> list[bytes]:
    rng = random.Random(1234)
    good = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    frame = bytes(good.pack(codec))
    bad_crc = frame[:-2] + bytes([frame[-2] ^ 0xFF, frame[-1]])
    # a well-formed MAVLink 2 frame with an unknown message id (0xFFFF00) and a valid-looking CRC field
    unknown = bytes([0xFD, 2, 0, 0, 7, 255, 190, 0x00, 0xFF, 0xFF, 1, 2, 0x12, 0x34])
    bad_len = bytes([0xFD, 200, 0, 0, 7, 255, 190, 76, 0, 0]) + b"\x00" * 20
    bad_flags = bytes([0xFD, 2, 0x80]) + frame[3:]
    out = [b"", b"\x00", b"\xfd", b"\xfe", frame[:7], frame[:-1], bad_crc, unknown, bad_len, bad_flags]
    out += [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))) for _ in range(300)]
    out += [b"\xfd" * 280, b"\xfe\xff" * 100, frame[:5] + frame]  # partial frame glued to a good one
    return out


def test_garbage_is_dropped_then_it_still_flies(start_sim, lockstep_link):
    sp = start_sim("--lockstep")
    link = lockstep_link(sp.port)
    for data in _garbage_frames(link.mav) * 3:
        link.send_raw(data)
    msgs = link.advance(1.5)
    status = [m for m in msgs if m.get_type() == "SYS_STATUS"]
    assert status and status[-1].errors_comm > 300  # counted
    assert sp.proc.poll() is None
    ack, _ = link.command(mav.MAV_CMD_DO_SET_MODE, 1, GUIDED)
    assert ack.result == 0
    ack, _ = link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == 0
    ack, _ = link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
    assert ack.result == 0
    for data in _garbage_frames(link.mav):  # more garbage mid-flight
        link.send_raw(data)
    msgs = link.advance(5.0)
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert abs(lp.z + 3.0) < 0.2


def test_signing_required_and_signed_output(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--signing-key", "perimeter secret")
    assert "signing=on" in sp.ready_line
    key = hashlib.sha256(b"perimeter secret").digest()
    unsigned = lockstep_link(sp.port)
    unsigned.send(mav.MAVLink_command_long_message(1, 1, 31010, 0, 1.0, 0, 0, 0, 0, 0, 0))
    got = unsigned.recv_all(timeout_s=1.0)
    assert not any(m.get_type() == "COMMAND_ACK" for m in got)  # not obeyed
    assert any(m.get_type() == "STATUSTEXT" and "Signing required" in m.text for m in got)
    wrong = lockstep_link(sp.port, signing_key=hashlib.sha256(b"wrong").digest())
    wrong.send(mav.MAVLink_command_long_message(1, 1, 31010, 0, 1.0, 0, 0, 0, 0, 0, 0))
    assert not any(m.get_type() == "COMMAND_ACK" for m in wrong.recv_all(timeout_s=1.0))
    signed = lockstep_link(sp.port, signing_key=key)
    msgs = signed.advance(2.0)
    assert msgs[-1].result_param2 == 2000
    # every frame the vehicle sent carries the signature flag and verifies with the key
    assert all(raw[0] == 0xFD and raw[2] & 0x01 for raw in signed.raw)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert hb and all(m._signed for m in msgs)
    status = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert status.errors_count1 >= 2


def test_key_from_hex():
    from perimeter_mav.mavwire import signing_key_from_text

    hexkey = "ab" * 32
    assert signing_key_from_text(hexkey) == bytes.fromhex(hexkey)
    assert signing_key_from_text("pass") == hashlib.sha256(b"pass").digest()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_clean_exit_on_signal(start_sim, sig):
    sp = start_sim("--autopilot", "px4", "--vehicle", "rover")
    assert sp.ready_line.startswith("perimeter-sim ready: rover px4 sysid=1 udp=127.0.0.1:")
    assert sp.stop(sig=sig) == 0
    assert "Traceback" not in sp.exit_stderr


@pytest.mark.parametrize(
    "args",
    [
        ["--vehicle", "plane"],
        ["--home", "1,2"],
        ["--home", "91,0,0,0"],
        ["--out", "nohost"],
        ["--param", "NOT_A_PARAM=1"],
        ["--param", "WPNAV_SPEED=fast"],
        ["--speedup", "0"],
        ["--speedup", "2", "--lockstep"],
        ["--signing-key", ""],
        ["--sysid", "0"],
        ["--bogus"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(args):
    res = subprocess.run(
        [sys.executable, "-m", "sim", "--port", "0", *args], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 2, res
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("perimeter-sim: error:"), res.stderr
    assert res.stdout == ""


def test_help_documents_lockstep():
    res = subprocess.run([sys.executable, "-m", "sim", "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0
    assert "31010" in res.stdout and "result_param2" in res.stdout and "14560" in res.stdout


def test_port_in_use_is_a_clean_error(start_sim):
    sp = start_sim("--lockstep")
    res = subprocess.run(
        [sys.executable, "-m", "sim", "--port", str(sp.port)], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 2 and "cannot listen" in res.stderr


def test_a_pair_started_together_is_stopped_together_when_one_fails():
    """start_sims: both vehicles start at once; if one cannot, the other one does not outlive the failure."""
    import os
    import time

    from perimeter_mav.runner.processes import SimStartError, start_sims

    marker = f"--home=-35.36{os.getpid() % 10000:04d}1,149.1653,584,0"  # finds the healthy one in /proc
    with pytest.raises(SimStartError, match=r"^bad: perimeter-sim exited with 2: .*--vehicle"):
        start_sims([("good", ["--lockstep", marker]), ("bad", ["--lockstep", "--vehicle", "submarine"])])

    def alive() -> bool:
        for pid in os.listdir("/proc"):
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    if marker.encode() in f.read():
                        return True
            except OSError:
                continue
        return False

    deadline = time.monotonic() + 10.0
    while alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive()
