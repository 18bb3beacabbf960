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
from sfsmc.model.robot import load_robot
from sfsmc.simulation.results import SimulationResult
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
    from sfsmc.control.controllers.controller import Controller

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


# -- compact offline page ----------------------------------------------------------------------
def ur5_collada(name: str = "upperarm.dae") -> Path:
    from sfsmc.model.sources import example_robot_data_share

    return example_robot_data_share() / "robots/ur_description/meshes/ur5/visual" / name


def test_pack_array_round_trips_exactly():
    from sfsmc.viz.compact import pack_array, unpack_array

    rng = np.random.default_rng(3)
    for width, stride in ((2, 1), (2, 3), (4, 2)):
        values = rng.integers(0, 1 << (8 * width), size=600 * stride)
        packed = pack_array(values, stride, width)
        assert packed["n"] == len(values) and len(packed["b"].data) == width * len(values)
        assert np.array_equal(unpack_array(packed), values)


def test_packed_collada_keeps_indices_exact_and_floats_within_a_level():
    from lxml import etree

    from sfsmc.viz.compact import pack_collada, unpack_collada

    text = ur5_collada().read_text()
    skeleton, arrays = pack_collada(text)
    assert len(skeleton) < 0.05 * len(text) and len(arrays) >= 4
    assert "<!--sfsmc:" in skeleton and "<library_materials>" in skeleton
    before = etree.fromstring(text.encode())
    after = etree.fromstring(unpack_collada(skeleton, arrays).encode())
    assert [e.tag for e in before.iter()] == [e.tag for e in after.iter()]
    compared = 0
    for old, new in zip(before.iter(), after.iter(), strict=True):
        tag = etree.QName(old).localname
        if tag in ("p", "vcount"):
            assert old.text.split() == new.text.split()
            compared += 1
        elif tag == "float_array":
            x, y = np.array(old.text.split(), float), np.array(new.text.split(), float)
            stride = int(old.getparent().find(".//{*}accessor").get("stride", 1))
            span = np.ptp(x.reshape(-1, stride), axis=0)
            error = np.abs(x - y).reshape(-1, stride)
            assert np.all(error <= span / 131070 * (1 + 1e-9) + 1e-12), tag
            compared += 1
        elif old.text and old.text.strip():
            assert old.text == new.text  # everything else is untouched
    assert compared >= 6


def test_short_or_bad_arrays_stay_as_text():
    from sfsmc.viz.compact import pack_collada

    short = '<source id="s"><float_array count="3">1 2 3</float_array></source>'
    odd = '<source id="s"><float_array>' + " nan" * 100 + "</float_array></source>"
    for text in (short, odd):
        skeleton, arrays = pack_collada(text)
        assert skeleton == text and arrays == []


def test_animation_tracks_are_float32_arrays(paper_arm):
    import umsgpack

    window = _RecordingWindow()
    vis = _visualizer(window)
    from sfsmc.viz.animation import _compose

    meta = _compose(vis, RobotDrawing(paper_arm), still_result(paper_arm), speed=1.0, fps=10.0)
    commands = [umsgpack.unpackb(c) for c in window.commands]
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = animation["animations"]
    assert len(clips) == len(meta["nodes"])
    track = clips[-1]["clip"]["tracks"][1]
    assert track["type"] == "quaternion" and track["times"].type == 0x17
    quaternions = np.frombuffer(track["values"].data, "<f4").reshape(-1, 4)
    assert quaternions.shape == (meta["frames"], 4)
    assert np.allclose(np.linalg.norm(quaternions, axis=1), 1, atol=1e-6)


def test_the_ghost_shares_the_robots_meshes_in_the_page():
    import umsgpack

    ur5 = load_robot("ur5")
    window = _RecordingWindow()
    vis = _visualizer(window)
    drawing = RobotDrawing(ur5)
    drawing.draw(vis, ROBOT_PATH)
    size = sum(map(len, window.commands))
    ghost = drawing.draw(vis, GHOST_PATH, (0, 1, 0, 0.3), share_from=ROBOT_PATH)
    shared = [umsgpack.unpackb(c) for c in window.commands[-len(ghost) :]]
    assert all(c["type"] == "sfsmc_share" for c in shared)
    names = [n.path.rsplit("/", 1)[1] for n in ghost]
    assert [c["source"].rsplit("/", 1)[1] for c in shared] == names
    assert sum(map(len, window.commands)) - size < 0.01 * size  # the meshes travel once
    assert all(np.allclose(n.scale, 1) for n in ghost)  # UR5's meshes are at scale 1


def test_a_10_s_ur5_page_is_under_3_mb(tmp_path):
    ur5 = load_robot("ur5")
    out = export_html(still_result(ur5, duration=10.0), tmp_path / "ur5.html", robot=ur5, fps=30)
    size = out.stat().st_size
    assert size < 3e6, f"{size / 1e6:.2f} MB"
    assert (out.stat().st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_export_refuses_a_missing_folder_and_leaves_nothing(paper_arm, tmp_path):
    result = still_result(paper_arm)
    with pytest.raises(ScenarioError, match="does not exist"):
        export_html(result, tmp_path / "no" / "such" / "arm.html", robot=paper_arm)
    out = export_html(result, tmp_path / "arm.html", robot=paper_arm)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.html"]  # no temporary left
    assert out.read_text().rstrip().endswith("</html>")


# -- run directories: bad files, robot_source, compare runs --------------------------------------
def paper_run(folder: Path, paper_arm, **summary) -> Path:
    return fake_run(
        folder,
        paper_arm,
        {"robot": "paper_2dof", "joints": list(paper_arm.joint_names), "scenario": {}, **summary},
    )


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _corrupt(path: Path) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 3
    data[middle : middle + 64] = bytes(b ^ 0x5A for b in data[middle : middle + 64])
    path.write_bytes(bytes(data))


def _drop_q(path: Path) -> None:
    arrays = dict(np.load(path))
    del arrays["q"]
    np.savez(path, **arrays)


def _short_q(path: Path) -> None:
    arrays = dict(np.load(path))
    arrays["q"] = arrays["q"][:-3]
    np.savez(path, **arrays)


def _nan_q(path: Path) -> None:
    arrays = dict(np.load(path))
    arrays["q"][50:] = np.nan
    np.savez(path, **arrays)


BAD_TRAJECTORIES = {
    "empty": (lambda p: p.write_bytes(b""), "empty file"),
    "truncated": (_truncate, "truncated or corrupted"),
    "corrupted": (_corrupt, "truncated or corrupted"),
    "not a zip": (lambda p: p.write_text("hello"), "not an .npz archive"),
    "no q": (_drop_q, "no array 'q'"),
    "short q": (_short_q, r"q has shape \(98, 2\); want \(101, 2\)"),
    "diverged": (_nan_q, r"q is not finite from t = 0\.5 s on"),
}


@pytest.mark.parametrize("name", list(BAD_TRAJECTORIES))
def test_a_bad_trajectory_is_one_line_naming_the_file(name, paper_arm, tmp_path, capsys):
    from sfsmc.cli import main
    from sfsmc.exceptions import RunFileError

    run = paper_run(tmp_path / "run", paper_arm)
    spoil, message = BAD_TRAJECTORIES[name]
    spoil(run / "trajectory.npz")
    with pytest.raises(RunFileError, match=message) as caught:
        load_run(run)
    assert str(run / "trajectory.npz") in str(caught.value)
    assert main(["view", str(run), "--html", str(tmp_path / "out.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sfsmc: error: ") and "Traceback" not in err
    assert not (tmp_path / "out.html").exists()


BAD_SUMMARIES = {
    "empty": ("", "empty file"),
    "not JSON": ('{"robot": "paper_2dof",', r"not valid JSON \(.* at line 1 column 24\)"),
    "not UTF-8": (b"\xff\xfe\x00garbage", "not UTF-8"),
    "a list": ("[1, 2]", "holds a list, not a JSON object"),
    "cases a list": ('{"robot": "paper_2dof", "cases": [1]}', "'cases' must be an object"),
    "joints": ('{"robot": "paper_2dof", "joints": "j1"}', "'joints' must be a list"),
    "robot a number": ('{"robot": 5}', "'robot' must be a string"),
    "no robot": ("{}", "names no robot"),
    "robot_source": ('{"robot_source": [1]}', "robot_source must be an object"),
}


@pytest.mark.parametrize("name", list(BAD_SUMMARIES))
def test_a_bad_summary_is_one_line_naming_the_file(name, paper_arm, tmp_path, capsys):
    from sfsmc.cli import main
    from sfsmc.exceptions import RunFileError

    run = paper_run(tmp_path / "run", paper_arm)
    text, message = BAD_SUMMARIES[name]
    summary = run / "summary.json"
    summary.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(RunFileError, match=message) as caught:
        load_run(run)
    assert str(summary) in str(caught.value)
    assert main(["view", str(run), "--html", str(tmp_path / "out.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(summary) in err and "Traceback" not in err


def test_a_missing_summary_or_trajectory_or_folder_is_one_line(paper_arm, tmp_path, capsys):
    from sfsmc.cli import main

    run = paper_run(tmp_path / "run", paper_arm)
    (run / "trajectory.npz").unlink()
    with pytest.raises(FileNotFoundError, match=r"trajectory\.npz: no such trajectory"):
        load_run(run)
    (run / "summary.json").unlink()
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        load_run(run)
    assert main(["view", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err == f"sfsmc: error: {tmp_path / 'nowhere'}: not a run directory (no such folder)\n"


def robot_copy(tmp_path: Path) -> Path:
    """robots/paper_2dof copied to a folder of another name (no robot of that name exists)."""
    import shutil

    folder = tmp_path / "my_arm_folder"
    shutil.copytree(Path(__file__).parents[2] / "robots" / "paper_2dof", folder)
    (folder / "paper_2dof.urdf").rename(folder / "my_arm.urdf")
    (folder / "paper_2dof.srdf").rename(folder / "my_arm.srdf")
    toml = (folder / "robot.toml").read_text().replace("paper_2dof.", "my_arm.")
    (folder / "robot.toml").write_text(toml)
    return folder


def test_a_run_of_a_robot_folder_is_rebuilt_from_robot_source(tmp_path):
    from sfsmc.exceptions import RobotNotFoundError

    folder = robot_copy(tmp_path)
    robot = load_robot(folder, gravity=[0.0, 0.0, -3.7])
    source = {
        "name": "my_arm_folder",
        "urdf": str(folder / "my_arm.urdf"),
        "srdf": str(folder / "my_arm.srdf"),
        "lock": [],
        "keep": [],
        "gravity": [0.0, 0.0, -3.7],
        "package_dirs": [str(folder)],
    }
    summary = {"robot": "my_arm_folder", "joints": list(robot.joint_names), "scenario": {}}
    old = fake_run(tmp_path / "old", robot, summary)
    with pytest.raises(RobotNotFoundError, match=r"unknown robot 'my_arm_folder'.*no robot_source"):
        load_run(old)  # what a run without robot_source gets
    run = fake_run(tmp_path / "new", robot, {**summary, "robot_source": source})
    loaded, result = load_run(run)
    assert loaded.joint_names == robot.joint_names and result.n == 2
    assert np.allclose(loaded.gravity, [0.0, 0.0, -3.7])
    assert loaded.source.urdf == folder / "my_arm.urdf"
    assert np.allclose(loaded.model.armature, robot.model.armature)  # the SRDF was read
    assert RobotDrawing(loaded).has_visuals


def test_robot_source_locks_the_recorded_joints(tmp_path):
    full = load_robot("panda", lock=[])
    arm = load_robot("panda")  # fingers locked
    locked = [n for n in full.joint_names if n not in arm.joint_names]
    source = {
        "name": "panda",
        "urdf": str(arm.source.urdf),
        "srdf": None,
        "lock": locked,
        "keep": [],
        "gravity": [0, 0, -9.81],
        "package_dirs": [str(p) for p in arm.source.package_dirs],
    }
    summary = {"robot": "not-a-robot", "joints": list(arm.joint_names), "robot_source": source}
    robot, _ = load_run(fake_run(tmp_path / "run", arm, summary))
    assert robot.joint_names == arm.joint_names and len(locked) == 2


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        ({"urdf": "/no/such.urdf"}, FileNotFoundError, "robot_source.urdf = '/no/such.urdf' does"),
        ({"srdf": "/no/such.srdf"}, FileNotFoundError, "robot_source.srdf"),
        ({"lock": "j1"}, ValueError, "robot_source.lock = 'j1' must be a list of strings"),
        ({"gravity": [0, 0]}, ValueError, "robot_source.gravity = .* must be 3 finite numbers"),
        ({"name": 3}, ValueError, "robot_source.name = 3 must be a non-empty string"),
    ],
)
def test_a_bad_robot_source_names_the_field(change, error, message, paper_arm, tmp_path):
    source = {
        "name": "paper_2dof",
        "urdf": str(paper_arm.source.urdf),
        "srdf": None,
        "lock": [],
        "keep": [],
        "gravity": [0, 0, -9.8],
        "package_dirs": [],
        **change,
    }
    run = paper_run(tmp_path / "run", paper_arm, robot_source=source)
    with pytest.raises(error, match=message) as caught:
        load_run(run)
    assert str(run / "summary.json") in str(caught.value)


def compare_run(folder: Path, robot) -> Path:
    """A made-up `sfsmc compare` run: controller B's trajectory is A's moved by 0.2 rad."""
    folder.mkdir()
    first = still_result(robot)
    first.save(folder / "trajectory-A.npz")
    second = still_result(robot)
    second.q[:] += 0.2
    second.save(folder / "trajectory-B.npz")
    summary = {
        "plant": robot.name,
        "robot": robot.name,
        "scenario": {},
        "joints": list(robot.joint_names),
        "controllers": {"A": {}, "B": {}},
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_a_compare_run_says_which_controller_it_plays(paper_arm, tmp_path, capsys):
    from sfsmc.cli import main
    from sfsmc.viz import open_run

    run = compare_run(tmp_path / "cmp", paper_arm)
    first, second = open_run(run), open_run(run, "B")
    assert (first.case, second.case, first.cases) == ("A", "B", ("A", "B"))
    assert first.kind == "controller"
    assert np.allclose(second.result.q - first.result.q, 0.2)
    assert first.playing().startswith("playing controller 'A' (1 of 2: A, B)")
    with pytest.raises(ScenarioError, match=r"no case 'C' \(cases: A, B\)"):
        open_run(run, "C")

    assert main(["view", str(run), "--html", str(tmp_path / "b.html"), "--case", "B"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "sfsmc view: playing controller 'B' (2 of 2: A, B); --case LABEL plays another"
    text = (tmp_path / "b.html").read_text()
    assert '<div id="sfsmc-label">paper_2dof: controller B (2 of 2)</div>' in text
    assert '"case": "B"' in text and '"kind": "controller"' in text


def test_view_checks_the_html_target_before_reading_the_run(tmp_path, capsys):
    from sfsmc.cli import main

    target = tmp_path / "missing" / "x.html"
    assert main(["view", str(tmp_path / "nowhere"), "--html", str(target)]) == 2
    assert "the folder" in capsys.readouterr().err
