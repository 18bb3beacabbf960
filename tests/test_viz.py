"""sfsmc.viz and sfsmc.viz.server without a browser: the server's binding and lifetime, the
offline export, the run loading and the drawing of robots with and without visuals."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sfsmc.exceptions import ScenarioError, ViewerError
from sfsmc.robot import load_robot
from sfsmc.simulate import SimulationResult
from sfsmc.viz import (
    GHOST_PATH,
    ROBOT_PATH,
    LiveViewer,
    RobotDrawing,
    _RecordingWindow,
    _visualizer,
    check_playback,
    export_html,
    frame_times,
    load_run,
)
from sfsmc.viz.server import MeshcatServer

BARE_URDF = """<?xml version="1.0"?>
<robot name="bare">
  <link name="base"/>
  <link name="a"><inertial><mass value="1"/><origin xyz="0 0 0.25"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><mass value="1"/><origin xyz="0 0 0.2"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="5"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="5"/>
  </joint>
</robot>
"""


def bare_urdf(folder: Path) -> Path:
    """A 2-joint URDF without any visual geometry."""
    path = folder / "bare.urdf"
    path.write_text(BARE_URDF)
    return path


def still_result(robot, duration: float = 1.0, dt: float = 0.01) -> SimulationResult:
    """A made-up run: a slow sine on every joint, the reference a little ahead."""
    t = np.arange(round(duration / dt) + 1) * dt
    q = 0.3 * np.sin(np.outer(t, np.ones(robot.nv)))
    q_d = 0.3 * np.sin(np.outer(t + 0.1, np.ones(robot.nv)))
    zeros = np.zeros_like(q)
    return SimulationResult(
        t=t,
        q=q,
        v=zeros,
        q_d=q_d,
        v_d=zeros,
        a_d=zeros,
        tau=zeros,
        tau_commanded=zeros,
        e=q - q_d,
        S=zeros,
        disturbance=zeros,
        joint_names=robot.joint_names,
        dt=dt,
        substeps=1,
        controller="none",
    )


def fake_run(folder: Path, robot, summary: dict) -> Path:
    folder.mkdir()
    still_result(robot).save(folder / "trajectory.npz")
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def listening(pid: int) -> list[str]:
    """Local addresses (host:port) process ``pid`` listens on, from ``ss -ltnp``."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    return [line.split()[3] for line in out.splitlines() if f"pid={pid}," in line]


def port_open(port: int) -> bool:
    out = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True, check=True).stdout
    return any(line.split()[3].endswith(f":{port}") for line in out.splitlines())


def gone(pid: int) -> bool:
    """No such process, or only its zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ("Z", "X")


# -- the server ------------------------------------------------------------------------------
def test_server_listens_on_loopback_only_and_stops_on_close():
    server = MeshcatServer()
    addresses = listening(server.pid)
    assert len(addresses) == 2, addresses  # HTTP/websocket and ZeroMQ
    assert all(a.startswith("127.0.0.1:") for a in addresses), addresses
    assert f"127.0.0.1:{server.port}" in addresses
    assert server.web_url == f"http://127.0.0.1:{server.port}/static/"
    assert server.browsers() == 0
    server.close()
    server.close()  # idempotent
    assert gone(server.pid) and not port_open(server.port)


CHILD = """
import sys, time
from sfsmc.viz.server import MeshcatServer
server = MeshcatServer()
print(server.pid, server.port, flush=True)
time.sleep(120)
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_server_does_not_outlive_a_killed_parent(sig):
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True)
    try:
        pid, port = (int(x) for x in child.stdout.readline().split())
        assert listening(pid) and not gone(pid)
        child.send_signal(sig)
        child.wait(timeout=5)
        deadline = time.monotonic() + 3.0
        while not (gone(pid) and not port_open(port)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert gone(pid), f"server {pid} still running after its parent got {sig.name}"
        assert not port_open(port), f"port {port} still listening after {sig.name}"
    finally:
        child.kill()
        child.wait()


def test_a_server_that_does_not_answer_times_out():
    server = MeshcatServer(timeout=0.5, start_timeout=30.0)  # a busy machine starts slowly
    os.kill(server.pid, signal.SIGSTOP)  # alive, bound, silent
    try:
        started = time.monotonic()
        with pytest.raises(ViewerError, match=r"did not answer in 0\.5 s"):
            server.request(b"url")
        assert time.monotonic() - started < 2.0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(server.pid, signal.SIGCONT)
        server.close()
    assert gone(server.pid)
    with pytest.raises(ViewerError, match="not running"):
        server.request(b"url")


def test_live_viewer_refuses_a_wrong_q(paper_arm):
    with LiveViewer(paper_arm) as viewer:
        assert viewer.url.startswith("http://127.0.0.1:")
        viewer.update([0.1, 0.2])
        with pytest.raises(ScenarioError, match="2 joints"):
            viewer.update([0.1, 0.2, 0.3])
    assert gone(viewer.server.pid)


def test_tap_shows_every_nth_sample(paper_arm):
    from sfsmc.controllers.controller import Controller

    class Zero(Controller):
        def __call__(self, t, q, v, reference):
            return np.zeros(2)

    class Recorder:
        def __init__(self):
            self.seen = []

        def update(self, q):
            self.seen.append(np.array(q))

    recorder = Recorder()
    tapped = LiveViewer.tap(recorder, Zero(), every=3)
    for k in range(7):
        assert np.all(tapped(0.0, np.full(2, k), np.zeros(2), (None, None, None)) == 0)
    assert [s[0] for s in recorder.seen] == [0, 3, 6]
    assert repr(tapped) == repr(tapped.inner)


# -- drawing and export ----------------------------------------------------------------------
def drawn_paths(robot) -> tuple[list[str], list[str]]:
    window = _RecordingWindow()
    drawing = RobotDrawing(robot)
    vis = _visualizer(window)
    return (
        [n.path for n in drawing.draw(vis, ROBOT_PATH)],
        [n.path for n in drawing.draw(vis, GHOST_PATH, (0, 1, 0, 0.3))],
    )


def test_simple_geometry_and_the_ghost_are_drawn(paper_arm):
    robot, ghost = drawn_paths(paper_arm)
    assert robot == [
        f"{ROBOT_PATH}/{n}"
        for n in ("base_link_0", "link1_0", "link1_1", "link1_2", "link2_0", "link2_1", "link2_2")
    ]
    assert [p.rsplit("/", 1)[1] for p in ghost] == [p.rsplit("/", 1)[1] for p in robot]


def test_a_robot_without_visuals_gets_its_kinematics_drawn(tmp_path):
    robot = load_robot(bare_urdf(tmp_path))
    paths, _ = drawn_paths(robot)
    names = {p.rsplit("/", 1)[1] for p in paths}
    assert {"j1", "j2", "j1_axes", "j2_axes", "universe_to_j1", "j1_to_j2", "j2_to_tip"} <= names


def test_paper_tip_is_the_end_of_the_second_link(paper_arm):
    drawing = RobotDrawing(paper_arm)
    tip = drawing.tip_path(np.zeros((1, 2)))[0]
    assert np.linalg.norm(tip) > 1.5  # two links of 1 m, not the elbow


def test_frame_times_follow_speed_and_fps(paper_arm):
    result = still_result(paper_arm, duration=1.0)
    assert np.allclose(frame_times(result, 1.0, 10.0), np.arange(11) / 10)
    assert np.allclose(frame_times(result, 2.0, 10.0), np.arange(6) / 5)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ScenarioError, match="must be a number > 0"):
            check_playback(bad, 30.0)


def test_export_is_self_contained_and_never_overwrites(paper_arm, tmp_path):
    result = still_result(paper_arm)
    out = export_html(result, tmp_path / "arm.html", robot=paper_arm, fps=10.0)
    text = out.read_text()
    assert "<script src" not in text and "<link" not in text and "MeshCat.Viewer" in text
    assert '"frames": 11' in text and "viewer.handle_command_bytearray" in text
    before = out.read_bytes()
    with pytest.raises(ScenarioError, match="already exists"):
        export_html(result, out, robot=paper_arm)
    assert out.read_bytes() == before
    with pytest.raises(ScenarioError, match="needs robot="):
        export_html(result, tmp_path / "other.html")


def test_load_run_rebuilds_the_locked_joints(tmp_path):
    panda = load_robot("panda")  # fingers locked by default
    arm = list(panda.joint_names)
    run = fake_run(tmp_path / "a", panda, {"robot": "panda", "joints": arm, "scenario": {}})
    robot, result = load_run(run)
    assert robot.joint_names == tuple(arm) and result.n == 7

    keep_one = load_robot("panda", keep=["panda_finger_joint1"])
    joints = list(keep_one.joint_names)
    run = fake_run(tmp_path / "b", keep_one, {"robot": "panda", "joints": joints, "scenario": {}})
    robot, _ = load_run(run)
    assert list(robot.joint_names) == joints and robot.nv == 8


def test_load_run_refuses_other_joints_and_missing_runs(tmp_path, paper_arm):
    run = fake_run(tmp_path / "a", paper_arm, {"robot": "paper_2dof", "joints": [], "scenario": {}})
    (run / "summary.json").write_text(json.dumps({"robot": "ur5", "scenario": {}}))
    with pytest.raises(ScenarioError, match="are not ur5's"):
        load_run(run)
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        load_run(tmp_path / "nothing")
