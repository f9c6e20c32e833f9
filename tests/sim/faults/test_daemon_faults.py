"""Fault injection against the live daemon: every fault ends in a safe, logged state, no step lost.

Real parts only: ``radarnav sim`` and ``radarnav run`` as child processes on free loopback ports, the
faults produced by the sim's switches (``radarnav/<id>/sim/fault``) or by the operating system
(SIGKILL, an unwritable checkpoint). docs/reliability.md lists each fault with the test below.
The rig's daemons are forked from a fork server that has imported ``radarnav run`` already
(``tests.forked_daemon``: their own processes, the same code, arguments and log, without the seconds
of import of each start); the Zenoh router test, the corrupt-checkpoint test and the last life of the
SIGKILL test start it as a plain child.
"""

from __future__ import annotations

import contextlib
import json
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
import zenoh
from pymavlink import mavutil

from planner.protocol.zenoh_config import client_config, open_session
from radarnav.bundled_sim import SimHandle, bundled_sim
from sim.faults.client import inject_fault
from tests.forked_daemon import ForkedDaemon, start_forked_daemon
from tests.live_helpers import (
    DEFAULT,
    ROOT,
    assert_live_equals_offline,
    offline,
    radarnav,
    start_daemon,
    steps,
)
from tests.ports import free_tcp_port, free_udp_port

pytestmark = pytest.mark.timeout(300)

WORLD = ROOT / "missions" / "worlds" / "paper-room.yaml"
SPEEDUP = 10.0
VID = "uav1"
EXIT_ABORTED = 3
#: A daemon of the rig: a forked one (``tests.forked_daemon``) or a plain child process.
Daemon = subprocess.Popen[bytes] | ForkedDaemon


@dataclass
class Rig:
    sim: SimHandle
    session: zenoh.Session
    out: Path
    mission: Path = DEFAULT

    @property
    def log_path(self) -> Path:
        return self.out.parent / f"{self.out.name}.daemon.log"

    def log(self) -> str:
        return self.log_path.read_text() if self.log_path.exists() else ""

    def daemon(self, *extra: str, forked: bool = True) -> Daemon:
        """``radarnav run`` on the rig: forked from the preloaded fork server (``tests.forked_daemon``),
        or with ``forked=False`` a plain child that imports everything itself."""
        start = start_forked_daemon if forked else start_daemon
        return start(self.mission, self.sim.mavlink, self.sim.zenoh, self.out, 0, *extra)

    def fault(self, **params: Any) -> dict[str, Any]:
        return inject_fault(self.session, VID, **params)

    def wait_steps(self, n: int, proc: Daemon, timeout_s: float = 120) -> None:
        deadline = time.monotonic() + timeout_s
        while len(steps(self.out)) < n:
            assert proc.poll() is None, self.log()
            assert time.monotonic() < deadline, f"no step {n} within {timeout_s} s\n{self.log()}"
            time.sleep(0.02)

    def finish(self, proc: Daemon, timeout_s: float = 180) -> int:
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError(f"daemon did not finish\n{self.log()}") from None

    def assert_complete_and_offline(self) -> None:
        live = steps(self.out)
        mission, episode = offline(self.mission, 0)
        assert [s["step"] for s in live] == list(range(mission.steps)), self.log()
        assert_live_equals_offline(live, episode)


def short_mission(tmp_path: Path, n_steps: int) -> Path:
    """The rig's mission cut to ``n_steps`` steps (for the flights at speedup 1): the same rules."""
    data = yaml.safe_load(DEFAULT.read_text())
    data.update(name=f"{data['name']}-{n_steps}", steps=n_steps, world=str(WORLD))
    path = tmp_path / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@contextlib.contextmanager
def rig(
    tmp_path: Path, sim_extra: list[str] | None = None, speedup: float = SPEEDUP, mission: Path = DEFAULT
) -> Iterator[Rig]:
    out = tmp_path / "run"
    out.mkdir()
    with bundled_sim(mission, WORLD, 0, speedup, tmp_path / "sim.log", sim_extra) as sim:
        session = open_session(client_config(sim.zenoh))
        try:
            yield Rig(sim, session, out, mission)
        finally:
            session.close()


def tlog_positions(path: Path) -> np.ndarray:
    log = mavutil.mavlink_connection(str(path))
    pts = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pts.append((m.x, m.y))
    return np.asarray(pts)


def assert_inside_geofence(out: Path, margin_m: float = 0.35) -> None:
    pts = tlog_positions(out / "mission.tlog")
    assert pts.size and pts.min() >= -margin_m and pts.max() <= 10.0 + margin_m


def test_mavlink_silence_short_the_vehicle_returns_to_offboard_and_the_mission_completes(
    tmp_path: Path,
) -> None:
    """2 s of silence at speedup 1 (the failsafe's descent runs in sim time, the silence and
    COM_OF_LOSS_T in wall time: only at speedup 1 is this a 2 s silence of a real PX4): ~1 s after
    the last setpoint the vehicle falls back to Position and, without RC, sinks for ~1 s; the stream
    heard again, it returns to OFFBOARD by itself (as observed on a PX4 v1.16 SIH SITL) unless the
    daemon's re-engage after the telemetry gap is first, climbs back and the mission completes equal
    to the offline run (the mission cut to 6 steps: at speedup 1 each step is seconds of wall time)."""
    with rig(tmp_path, speedup=1.0, mission=short_mission(tmp_path, 6)) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        r.fault(kind="silence", seconds=2)
        assert r.finish(d, 240) == 0, r.log()
        log = r.log()
    r.assert_complete_and_offline()
    assert_inside_geofence(r.out)
    sim_log = (tmp_path / "sim.log").read_text()
    assert "offboard lost: failsafe POSCTL" in sim_log, sim_log
    # back in OFFBOARD: by itself (failsafe cleared) or by the daemon's re-engage, whichever is first
    back = r"POSCTL -> OFFBOARD \((offboard signal regained: failsafe cleared|commanded)\)"
    assert re.search(back, sim_log), sim_log
    assert "landed at" not in sim_log.split("offboard lost")[1], sim_log  # it never touched down
    assert "heartbeat lost" not in log and "mission aborted" not in log


@pytest.mark.parametrize("seconds", [5, 30])
def test_mavlink_silence_long_lands_the_vehicle_and_a_restart_resumes(tmp_path: Path, seconds: int) -> None:
    """A long silence: PX4's offboard-loss failsafe without RC (Position) sinks the vehicle to the
    ground and auto-disarms it COM_DISARM_LAND after touchdown. The daemon, hearing it again disarmed,
    stops (exit 3, summary aborted, checkpoint at the last observed step); a restart re-arms, takes
    off and resumes from the checkpoint; the mission completes equal to the offline run."""
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        r.fault(kind="silence", seconds=seconds)
        assert r.finish(d, 60 + seconds) == EXIT_ABORTED, r.log()
        log = r.log()
        gap = re.search(r"mission aborted: vehicle disarmed after a (\d+\.\d) s link loss", log)
        assert gap is not None and seconds <= float(gap.group(1)) <= seconds + 1.0, log
        assert "heartbeat lost" in log  # both are longer than the daemon's 3 s
        status = r.fault(kind="status")
        # landed and disarmed where it was, shown as OFFBOARD/disarmed as PX4 does; the daemon sends no
        # mode command to a landed, disarmed vehicle
        assert not status["armed"] and not status["in_air"] and status["mode"] == "OFFBOARD", status
        summary = json.loads((r.out / "summary.json").read_text())
        assert summary["status"] == "aborted"
        kept = steps(r.out)
        assert 3 <= len(kept) < 13
        assert json.loads((r.out / "checkpoint.json").read_text())["agent"]["step"] == len(kept)
        assert r.finish(r.daemon()) == 0, r.log()
        assert "resumed from checkpoint" in r.log()
    r.assert_complete_and_offline()
    assert_inside_geofence(r.out)
    sim_log = (tmp_path / "sim.log").read_text()
    after = sim_log.split("offboard lost: failsafe POSCTL", 1)[1]
    assert "landed at" in after and "auto disarm after landing" in after, sim_log
    assert after.index("landed at") < after.index("auto disarm after landing")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_holds_checkpoints_and_exits_0(tmp_path: Path, sig: signal.Signals) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        d.send_signal(sig)
        assert r.finish(d, 30) == 0, r.log()
        summary = json.loads((r.out / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        assert r.fault(kind="status")["mode"] == "AUTO.LOITER"
        assert json.loads((r.out / "checkpoint.json").read_text())["agent"]["step"] == len(steps(r.out))
        assert r.finish(r.daemon()) == 0, r.log()
    r.assert_complete_and_offline()


def test_vehicle_reboot_mid_mission_stops_then_resumes_on_restart(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(4, d)
        r.fault(kind="reboot")
        assert r.finish(d) == EXIT_ABORTED
        assert "vehicle rebooted mid-mission" in r.log()
        kept = steps(r.out)
        assert 4 <= len(kept) < 13
        assert r.finish(r.daemon()) == 0, r.log()  # re-arms, takes off, continues from the checkpoint
    r.assert_complete_and_offline()


@pytest.mark.parametrize(
    ("kind", "message"), [("refuse_offboard", "refused OFFBOARD"), ("refuse_arm", "refused to arm")]
)
def test_vehicle_refusing_offboard_or_arm(tmp_path: Path, kind: str, message: str) -> None:
    with rig(tmp_path) as r:
        r.fault(kind=kind, on=1)
        assert r.finish(r.daemon()) == EXIT_ABORTED
        assert message in r.log()
        status = r.fault(kind="status")
        assert status["mode"] != "OFFBOARD"
        assert steps(r.out) == []
        r.fault(kind=kind, on=0)
        assert r.finish(r.daemon()) == 0, r.log()
    r.assert_complete_and_offline()


def test_pilot_takeover_stops_commanding(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        r.fault(kind="mode", name="POSCTL")
        assert r.finish(d) == EXIT_ABORTED
        assert "pilot takeover: vehicle switched to POSCTL" in r.log()
        time.sleep(1.0)
        assert r.fault(kind="status")["mode"] == "POSCTL"  # the daemon did not fight the pilot
        kept = steps(r.out)
        assert 3 <= len(kept) < 13
    assert_live_equals_offline(kept, offline(DEFAULT, 0)[1][: len(kept)])


def test_radar_death_holds_the_vehicle(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        r.fault(kind="radar_die")
        assert r.finish(d) == EXIT_ABORTED
        log = r.log()
        assert "scan timeout" in log and "lost" in log
        assert r.fault(kind="status")["mode"] == "AUTO.LOITER"
        kept = steps(r.out)
    assert_live_equals_offline(kept, offline(DEFAULT, 0)[1][: len(kept)])


def test_radar_stall_is_retried(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        r.fault(kind="radar_stall", seconds=7)  # longer than one scan_timeout_s (5 s): a retry is needed
        assert r.finish(d) == 0, r.log()
        assert "attempt 1" in r.log()
    r.assert_complete_and_offline()


def test_radar_garbage_is_rejected_and_counted(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(2, d)
        r.fault(kind="radar_garbage", count=60)
        assert r.finish(d) == 0, r.log()
    rejected = json.loads((r.out / "summary.json").read_text())["counters"]["scans_rejected"]
    assert sum(rejected.values()) >= 30 and len(rejected) >= 3, rejected
    r.assert_complete_and_offline()


def test_zenoh_router_restart(tmp_path: Path) -> None:
    """Sim and daemon are clients of a separate router process, which is killed and restarted."""
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router_code = (
        "import signal, threading; from planner.protocol.zenoh_config import open_router; "
        f"s, ep = open_router(port={port}); print('router', ep, flush=True); threading.Event().wait()"
    )

    def start_router() -> subprocess.Popen[bytes]:
        p = subprocess.Popen([sys.executable, "-c", router_code], stdout=subprocess.PIPE, cwd=ROOT)
        assert p.stdout is not None and b"router" in p.stdout.readline()
        return p

    router = start_router()
    udp_out, udp_in = free_udp_port(), free_udp_port()
    out = tmp_path / "run"
    out.mkdir()
    sim_log = (tmp_path / "sim.log").open("ab")
    sim = subprocess.Popen(
        radarnav("sim", "--mission", str(DEFAULT), "--world", str(WORLD), "--speedup", str(SPEEDUP),
                 "--mavlink-out", f"udp:127.0.0.1:{udp_out}", "--mavlink-in", f"127.0.0.1:{udp_in}",
                 "--zenoh-connect", endpoint, "--noise", "0"), stdout=sim_log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        while b"sim: vehicle" not in (tmp_path / "sim.log").read_bytes():
            assert sim.poll() is None
            time.sleep(0.05)
        d = start_daemon(DEFAULT, f"udpin:127.0.0.1:{udp_out}", endpoint, out, 0)
        deadline = time.monotonic() + 120
        while len(steps(out)) < 3:
            assert d.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        router.send_signal(signal.SIGKILL)
        router.wait()
        time.sleep(2.0)
        router = start_router()
        assert d.wait(timeout=180) == 0, (out.parent / "run.daemon.log").read_text()
    finally:
        for p in (sim, router):
            p.terminate()
            p.wait(timeout=20)
        sim_log.close()
    assert [s["step"] for s in steps(out)] == list(range(13))
    assert_live_equals_offline(steps(out), offline(DEFAULT, 0)[1])


def test_sigkill_20_times_at_random_steps(tmp_path: Path) -> None:
    """20 SIGKILLs at random steps (sorted, repeats allowed) and random moments within the step.

    Why 20: the 20 sorted targets of seed 2026 hit 10 of the 12 steps, 7 of them more than once, so
    lives are killed both mid-mission and right after re-engaging (a repeat kills the first move of
    a life that resumed at that step); the 0-0.3 s delays fall anywhere in a step at the rig's speedup
    (a hop is ~0.3 s of wall time at 5): in the move, the scan, the step-log line, the checkpoint.
    The 20 killed lives are forked (see the module); the last one, which completes the mission, is a
    plain child."""
    rng = np.random.default_rng(2026)
    targets = np.sort(rng.integers(0, 12, size=20))
    with rig(tmp_path) as r:
        resumable = 0  # lives started with a checkpoint on disk
        for target in targets:
            resumable += (r.out / "checkpoint.json").exists()
            engaged = r.log().count("OFFBOARD confirmed")
            d = r.daemon()
            deadline = time.monotonic() + 60
            while r.log().count("OFFBOARD confirmed") <= engaged or len(steps(r.out)) < target:
                assert d.poll() is None and time.monotonic() < deadline, r.log()
                time.sleep(0.01)
            time.sleep(float(rng.uniform(0.0, 0.3)))  # mid-move, mid-scan or mid-checkpoint
            d.send_signal(signal.SIGKILL)
            d.wait(timeout=10)
        resumable += (r.out / "checkpoint.json").exists()
        assert r.finish(r.daemon(forked=False)) == 0, r.log()
        assert r.log().count("resumed from checkpoint") == resumable >= 19
    r.assert_complete_and_offline()


@pytest.mark.parametrize("fault", ["disk_full", "not_writable"])
def test_checkpoint_write_failure_holds_and_keeps_the_last_checkpoint(tmp_path: Path, fault: str) -> None:
    """Faults made on demand at checkpoint time: ``disk_full`` - the temporary file is a symlink to
    /dev/full, so the kernel answers ENOSPC; ``not_writable`` - its name is taken by a directory
    (EISDIR; works as root, where a read-only chmod would not stop the write)."""
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(3, d)
        deadline = time.monotonic() + 30
        cp = r.out / "checkpoint.json"  # written atomically; step 3's follows its step-log line
        while not cp.exists() or json.loads(cp.read_text())["agent"]["step"] < 3:
            assert time.monotonic() < deadline and d.poll() is None, r.log()
            time.sleep(0.005)
        blocker = r.out / ".checkpoint.json.tmp"
        while True:  # the daemon's own temporary file may exist for an instant
            try:
                blocker.symlink_to("/dev/full") if fault == "disk_full" else blocker.mkdir()
                break
            except FileExistsError:
                time.sleep(0.001)
        assert r.finish(d) == EXIT_ABORTED
        log = r.log()
        assert "cannot write" in log and ("No space left" in log or fault != "disk_full")
        assert r.fault(kind="status")["mode"] == "AUTO.LOITER"
        saved = json.loads((r.out / "checkpoint.json").read_text())  # still a valid checkpoint
        assert saved["agent"]["step"] >= 3
        if blocker.is_dir():
            blocker.rmdir()
        blocker.unlink(missing_ok=True)
        assert r.finish(r.daemon()) == 0, r.log()
    r.assert_complete_and_offline()


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_corrupt_checkpoint_at_start_is_refused(tmp_path: Path, damage: str) -> None:
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(2, d)
        d.send_signal(signal.SIGKILL)
        d.wait(timeout=10)
        path = r.out / "checkpoint.json"
        good = path.read_bytes()
        bad = b"\x00garbage{" if damage == "garbage" else good[: len(good) // 2]
        path.write_bytes(bad)
        proc = subprocess.run(
            radarnav("run", str(DEFAULT), "--mavlink", r.sim.mavlink, "--zenoh-connect", r.sim.zenoh,
                     "--out", str(r.out)), capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert proc.returncode == 2
        assert "corrupt or truncated" in proc.stderr and "refusing to start" in proc.stderr
        assert path.read_bytes() == bad  # never silently reset
