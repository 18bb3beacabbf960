"""A real browser (Debian's headless Chromium through Playwright) opens what sfsmc.viz makes.

Checks that the robot is drawn (its meshes are in Meshcat's scene tree and the renderer draws
far more triangles than an empty scene) and that the animation plays and shows Pinocchio's
forward kinematics at the frame times, for the offline HTML file (file://, every network
request refused) and for the live page of our server. A page exported without the robot
must fail the "drawn" check.

``SFSMC_SCREENSHOTS=docs/figures pytest tests/viz/test_browser.py`` also writes
``viewer_paper_2dof.png`` and ``viewer_ur5.png`` there.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from sfsmc.cases.serialize import jsonable
from sfsmc.cases.track import track
from sfsmc.model.robot import load_robot
from sfsmc.viz import LiveViewer, export_html, load_run

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: Triangles Meshcat's empty scene draws (its background), measured: 2.
EMPTY_SCENE_TRIANGLES = 2


def make_run(out: Path, target: str, duration: float) -> Path:
    """A short ``sfsmc track`` run directory (trajectory.npz and summary.json; no figures)."""
    samples = None if target.startswith("paper") else 256
    run = track(target, duration=duration, samples=samples)
    out.mkdir()
    run.cases[0].result.save(out / "trajectory.npz")
    (out / "summary.json").write_text(json.dumps(jsonable(run.summary())))
    return out


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.fail(
            f"{CHROMIUM} is missing: install Debian's chromium (apt-get install -y chromium; "
            ".ci/run does); never `playwright install`"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        handle = playwright.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        yield handle
        handle.close()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        "paper": make_run(root / "paper", "paper_table2", 1.0),
        "ur5": make_run(root / "ur5", "ur5", 0.5),
    }


def open_page(browser, url: str, offline: bool, small: bool = False):
    """A page at ``url``; offline refuses every request that is not file:// or data:.

    ``small`` renders at 480 x 320 (software WebGL is slow on a 100k-triangle arm) unless
    screenshots are asked for.
    """
    size = (480, 320) if small and not os.environ.get("SFSMC_SCREENSHOTS") else (960, 640)
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    errors: list[str] = []
    refused: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    if offline:

        def route(request_route):
            url = request_route.request.url
            if url.startswith(("file:", "data:", "blob:")):
                request_route.continue_()
            else:
                refused.append(url)
                request_route.abort()

        page.route("**/*", route)
    page.goto(url)
    page.errors, page.refused = errors, refused
    return page


def wait_for_scene(page, timeout: float = 60.0) -> None:
    page.wait_for_function(
        "() => window.viewer && viewer.scene_tree.find(['meshcat','sfsmc','trace','actual'])"
        ".object.type !== 'Object3D'",
        timeout=timeout * 1000,
    )


def robot_drawn(page, min_triangles: int = 100) -> bool:
    """The robot's meshes are in the scene tree and the renderer draws far above empty."""
    stats = page.evaluate(
        """() => {
        let meshes = 0;
        const root = viewer.scene_tree.find(['meshcat', 'sfsmc', 'robot']).object;
        root.traverse(o => {
            const p = o.geometry && o.geometry.attributes && o.geometry.attributes.position;
            if (o.isMesh && p && p.count > 0) meshes += 1;
        });
        viewer.render();
        return {meshes: meshes, triangles: viewer.renderer.info.render.triangles};
    }"""
    )
    return stats["meshes"] > 0 and stats["triangles"] > EMPTY_SCENE_TRIANGLES + min_triangles


def drawn_within(page, timeout: float = 20.0) -> bool:
    """:func:`robot_drawn`, asked again until it holds or ``timeout`` s pass: a live viewer's
    meshes may arrive after the trace that :func:`wait_for_scene` waits for (a loaded CI
    machine took longer than one look)."""
    deadline = time.monotonic() + timeout
    while not robot_drawn(page):
        if time.monotonic() > deadline:
            return False
        page.wait_for_timeout(200)
    return True


def poses_at(page, paths: list[str], times: list[float]) -> list[list[tuple]]:
    """Pause the animation, seek each time [s of playback]; each node's position, quaternion."""
    return page.evaluate(
        """([paths, times]) => {
        viewer.animator.pause();
        return times.map(time => {
            viewer.animator.seek(time);
            return paths.map(path => {
                const o = viewer.scene_tree.find(['meshcat'].concat(path.split('/'))).object;
                return [o.position.toArray(), o.quaternion.toArray()];
            });
        });
    }""",
        [paths, times],
    )


@functools.cache
def _visual_model(robot):
    return robot.visual_model()


def expected_pose(robot, result, geometry_name: str, t: float):
    """Pinocchio's forward kinematics of a visual geometry at simulated time ``t`` [s]."""
    model, geometry = _visual_model(robot)
    data = model.createData()
    q = np.array([np.interp(t, result.t, result.q[:, j]) for j in range(robot.nv)])
    obj = geometry.geometryObjects[geometry.getGeometryId(geometry_name)]
    pin.forwardKinematics(model, data, robot.configuration(q))
    placement = data.oMi[obj.parentJoint] * obj.placement
    quaternion = pin.Quaternion(placement.rotation)
    return placement.translation.copy(), np.array(
        [quaternion.x, quaternion.y, quaternion.z, quaternion.w]
    )


def check_follows_kinematics(page, robot, result, speed: float, fps: float) -> None:
    """At two frame times the links sit where Pinocchio puts them, and they have moved."""
    frames = page.evaluate("window.sfsmc ? window.sfsmc.frames : null") or len(result.t)
    names = [g.name for g in _visual_model(robot)[1].geometryObjects][-2:]
    playback = [k / fps for k in (3, min(frames - 1, int(0.9 * fps / speed)))]
    seen = poses_at(page, [f"sfsmc/robot/{n}" for n in names], playback)
    for at, poses in zip(playback, seen, strict=True):
        for name, (position, quaternion) in zip(names, poses, strict=True):
            want_p, want_q = expected_pose(robot, result, name, result.t[0] + at * speed)
            assert np.allclose(position, want_p, atol=1e-5), (name, at, position, want_p)
            error = min(
                np.abs(np.subtract(quaternion, want_q)).max(),
                np.abs(np.add(quaternion, want_q)).max(),
            )
            assert error < 1e-5, (name, at, quaternion, want_q)
    moved = max(np.linalg.norm(np.subtract(a[0], b[0])) for a, b in zip(*seen, strict=True))
    assert moved > 1e-3, "the animation does not move the robot"


def check_playing(page) -> None:
    """The animation started by itself (its clock moved), and it advances when replayed."""
    state = page.evaluate(
        "({n: viewer.animator.actions.length, playing: viewer.animator.playing,"
        " t: viewer.animator.time})"
    )
    assert state["n"] > 0 and (state["playing"] or state["t"] > 0), state
    # Slowed 10x, so that a slow software-rendered frame cannot reach the end in one step.
    page.evaluate(
        "viewer.animator.mixer.timeScale = 0.1; viewer.animator.reset(); viewer.animator.play()"
    )
    first = page.evaluate("viewer.animator.actions[0].time")
    # A software-rendered frame can take long on a busy machine: wait for frames (up to 10 s)
    # rather than a fixed 300 ms, then check the clock advanced as before.
    with contextlib.suppress(PlaywrightTimeout):
        page.wait_for_function(
            f"viewer.animator.actions[0].time > {first} + 0.005", timeout=10_000, polling=100
        )
    second = page.evaluate("viewer.animator.actions[0].time")
    page.evaluate("viewer.animator.mixer.timeScale = 1")
    assert second > first + 0.005, (first, second)


def screenshot(page, name: str) -> None:
    folder = os.environ.get("SFSMC_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        page.evaluate("viewer.animator.pause(); viewer.animator.seek(0.4); viewer.render()")
        page.wait_for_timeout(300)
        page.screenshot(path=str(Path(folder) / name))


def test_exported_html_draws_and_plays_the_paper_arm_offline(browser, runs, tmp_path):
    robot, result = load_run(runs["paper"])
    html = export_html(runs["paper"], tmp_path / "paper.html", fps=30.0)
    page = open_page(browser, html.as_uri(), offline=True)
    page.wait_for_function("window.sfsmc && window.sfsmc.ready", timeout=30000)
    wait_for_scene(page)
    assert robot_drawn(page)
    check_playing(page)
    check_follows_kinematics(page, robot, result, speed=1.0, fps=30.0)
    assert page.refused == [] and page.errors == []
    screenshot(page, "viewer_paper_2dof.png")
    page.close()


def test_the_drawn_check_fails_without_the_robot(browser, runs, tmp_path):
    html = export_html(runs["paper"], tmp_path / "empty.html", draw_robot=False)
    page = open_page(browser, html.as_uri(), offline=True)
    page.wait_for_function("window.sfsmc && window.sfsmc.ready", timeout=30000)
    wait_for_scene(page)
    assert robot_drawn(page) is False
    assert page.evaluate("viewer.renderer.info.render.triangles") <= EMPTY_SCENE_TRIANGLES
    page.close()


def test_exported_html_of_ur5_draws_its_meshes_offline(browser, runs, tmp_path):
    robot, result = load_run(runs["ur5"])
    html = export_html(runs["ur5"], tmp_path / "ur5.html", fps=30.0, speed=0.5)
    page = open_page(browser, html.as_uri(), offline=True, small=True)
    page.wait_for_function("window.sfsmc && window.sfsmc.ready", timeout=60000)
    wait_for_scene(page)
    assert robot_drawn(page, min_triangles=50_000)  # the Collada meshes: ~96k triangles
    check_all_triangles(page, robot)
    check_ghost_shares_meshes(page, robot)
    check_follows_kinematics(page, robot, result, speed=0.5, fps=30.0)
    check_mesh_as_meshcat_loads_it(page, robot, "upper_arm_link_0")
    assert page.refused == [] and page.errors == []
    screenshot(page, "viewer_ur5.png")
    page.close()


def mesh_triangles(page, root: str, name: str) -> int:
    return page.evaluate(
        """([root, name]) => {
        const g = viewer.scene_tree.find(['meshcat', 'sfsmc', root, name, '<object>'])
            .object.geometry;
        return (g.index ? g.index.count : g.attributes.position.count) / 3;
    }""",
        [root, name],
    )


def check_all_triangles(page, robot) -> None:
    """Every mesh has all its triangles: at least as many as coal reads from the same file."""
    for obj in _visual_model(robot)[1].geometryObjects:
        drawn = mesh_triangles(page, "robot", obj.name)
        assert obj.geometry.num_tris <= drawn <= 1.001 * obj.geometry.num_tris, obj.name


def check_ghost_shares_meshes(page, robot) -> None:
    """The reference ghost draws the robot's own geometry, recoloured and transparent."""
    names = [g.name for g in _visual_model(robot)[1].geometryObjects]
    shared = page.evaluate(
        """(names) => names.map(name => {
        const find = root => viewer.scene_tree.find(['meshcat', 'sfsmc', root, name, '<object>'])
            .object;
        const ghost = find('reference');
        return ghost.geometry === find('robot').geometry && ghost.material.transparent &&
            ghost.material.opacity < 1;
    })""",
        names,
    )
    assert shared == [True] * len(names)


def check_mesh_as_meshcat_loads_it(page, robot, name: str) -> None:
    """The packed mesh is the one meshcat's own loader reads from the original Collada text.

    The original file's command (as meshcat sends it, uncompressed) is replayed into the page
    at a scratch path; same triangles, groups and materials; positions within a quantisation
    level (1/131070 of a component's range, 4 um here), normals within 1e-4.
    """
    import base64

    import umsgpack
    from pinocchio.visualize.meshcat_visualizer import DaeMeshGeometry

    obj = _visual_model(robot)[1].geometryObjects[_visual_model(robot)[1].getGeometryId(name)]
    original = DaeMeshGeometry(obj.meshPath)
    original.path = type("Path", (), {"lower": lambda self: "/meshcat/check/original"})()
    packed = base64.b64encode(umsgpack.packb(original.lower())).decode()
    diff = page.evaluate(
        """([packed, name]) => {
        const text = atob(packed), bytes = new Uint8Array(text.length);
        for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
        viewer.handle_command_bytearray(bytes);
        const a = viewer.scene_tree.find(['meshcat', 'check', 'original', '<object>']).object;
        const b = viewer.scene_tree.find(['meshcat', 'sfsmc', 'robot', name, '<object>']).object;
        const pa = a.geometry.attributes.position.array, pb = b.geometry.attributes.position.array;
        const na = a.geometry.attributes.normal.array, nb = b.geometry.attributes.normal.array;
        let dp = 0, dn = 0;
        for (let i = 0; i < pa.length; i++) dp = Math.max(dp, Math.abs(pa[i] - pb[i]));
        for (let i = 0; i < na.length; i++) dn = Math.max(dn, Math.abs(na[i] - nb[i]));
        const look = o => JSON.stringify([o.geometry.groups, [o.material].flat(9).map(m =>
            m && [m.type, m.color && m.color.getHex(), m.specular && m.specular.getHex(),
                  m.shininess, m.opacity, m.transparent, m.map === undefined])]);
        a.visible = false;  // (deleting it trips meshcat's dispose of a Collada material)
        viewer.set_dirty();
        return {counts: [pa.length, pb.length, na.length, nb.length], dp: dp, dn: dn,
                same_look: look(a) === look(b), look: look(b)};
    }""",
        [packed, name],
    )
    counts = diff["counts"]
    assert counts[0] == counts[1] > 0 and counts[2] == counts[3] == counts[0], diff
    assert diff["same_look"], diff
    assert diff["dp"] < 1e-5 and diff["dn"] < 1e-4, diff


def test_a_compare_page_names_the_controller_it_plays(browser, tmp_path):
    from .test_viz import compare_run

    robot = load_robot("paper_2dof")
    run = compare_run(tmp_path / "cmp", robot)
    html = export_html(run, tmp_path / "b.html", case="B")
    page = open_page(browser, html.as_uri(), offline=True)
    page.wait_for_function("window.sfsmc && window.sfsmc.ready", timeout=30000)
    label = page.evaluate("document.getElementById('sfsmc-label').textContent")
    assert label == "paper_2dof: controller B (2 of 2)"
    assert page.evaluate("[window.sfsmc.case, window.sfsmc.cases]") == ["B", ["A", "B"]]
    assert page.title() == "sfsmc: paper_2dof: controller B (2 of 2)"
    assert page.refused == [] and page.errors == []
    page.close()


def test_live_page_draws_and_plays_a_run(browser, runs):
    robot, result = load_run(runs["paper"])
    with LiveViewer(robot) as viewer:
        viewer.show_run(result, speed=2.0, fps=20.0)
        page = open_page(browser, viewer.url, offline=False)
        wait_for_scene(page, timeout=20)
        assert viewer.server.browsers() == 1
        assert drawn_within(page)
        check_playing(page)
        check_follows_kinematics(page, robot, result, speed=2.0, fps=20.0)
        assert page.errors == []
        page.close()


def test_live_viewer_update_moves_the_robot(browser, paper_arm):
    q = np.array([0.7, -1.1])
    with LiveViewer(paper_arm) as viewer:
        page = open_page(browser, viewer.url, offline=False)
        page.wait_for_function(
            "() => { let n = 0; window.viewer && viewer.scene_tree.find(['meshcat','sfsmc',"
            "'robot','link2_2']).object.traverse(o => { n += o.isMesh ? 1 : 0; }); return n; }",
            timeout=20000,
        )
        assert robot_drawn(page)
        viewer.update(q)
        want, _ = expected_pose(paper_arm, _Still(q), "link2_0", 0.0)
        page.wait_for_function(
            "([x, z]) => { const p = viewer.scene_tree.find(['meshcat','sfsmc','robot',"
            "'link2_0']).object.position; return Math.abs(p.x - x) < 1e-6 && "
            "Math.abs(p.z - z) < 1e-6; }",
            arg=[float(want[0]), float(want[2])],
            timeout=10000,
        )
        page.close()


def test_a_robot_without_visuals_is_drawn_from_its_kinematics(browser, tmp_path):
    from .test_viz import bare_urdf, still_result

    robot = load_robot(bare_urdf(tmp_path))
    html = export_html(still_result(robot), tmp_path / "bare.html", robot=robot)
    page = open_page(browser, html.as_uri(), offline=True)
    page.wait_for_function("window.sfsmc && window.sfsmc.ready", timeout=30000)
    wait_for_scene(page)
    assert robot_drawn(page, min_triangles=50)
    page.close()


class _Still:
    """A one-sample 'result' holding q, for expected_pose."""

    def __init__(self, q: np.ndarray) -> None:
        self.t = np.array([0.0, 1.0])
        self.q = np.vstack([q, q])
