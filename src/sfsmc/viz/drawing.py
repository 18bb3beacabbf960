"""A robot drawn in Meshcat from its visual model, or from its kinematics without one.

Meshes and primitives go through Pinocchio's ``MeshcatVisualizer``; a robot without visual
geometry gets a ball at each joint, a rod from each joint to the next and a small triad per
joint frame. A ghost is a transparent recoloured copy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import ScenarioError
from .scene import SKELETON_RGBA

if TYPE_CHECKING:
    from ..model.robot import Robot


@dataclass(frozen=True)
class Node:
    """One drawn object that moves with a joint.

    Attributes:
        path: Meshcat path under ``/meshcat``.
        joint: Pinocchio joint id it is attached to (0: the fixed base).
        offset: Its placement in the joint frame, a 4x4 homogeneous matrix [m].
        scale: Mesh scale along its axes (applied once; animations move, never rescale).
    """

    path: str
    joint: int
    offset: np.ndarray
    scale: np.ndarray


class RobotDrawing:
    """A robot's visual model and the Meshcat nodes drawn from it.

    Args:
        robot: The robot; its :meth:`~sfsmc.model.robot.Robot.visual_model` is drawn.
    """

    def __init__(self, robot: Robot) -> None:
        import pinocchio as pin

        self.robot = robot
        self.model, self.geometry = robot.visual_model()
        self.data = self.model.createData()
        if list(self.model.names)[1:] != list(robot.joint_names):
            raise ScenarioError(f"{robot.name}: the visual model's joints differ from the robot's")
        self._pin = pin

    @property
    def has_visuals(self) -> bool:
        return self.geometry.ngeoms > 0

    # -- kinematics --------------------------------------------------------------------------
    def _kinematics(self, q: np.ndarray) -> None:
        self._pin.forwardKinematics(self.model, self.data, self.robot.configuration(q))

    def transforms(self, nodes: Sequence[Node], q: np.ndarray, scaled: bool = True) -> list:
        """World placement (4x4) of each node at joint positions ``q`` [rad or m]."""
        self._kinematics(q)
        out = []
        for node in nodes:
            matrix = self.data.oMi[node.joint].homogeneous @ node.offset
            if scaled:
                matrix[:3, :3] = matrix[:3, :3] * node.scale
            out.append(matrix)
        return out

    def tip(self) -> tuple[int, np.ndarray]:
        """The end effector: (joint id, placement in its frame).

        The model's last frame; when that sits on its joint's origin (a link frame, as on the
        paper's arm), the farthest visual geometry origin of that joint instead, or, with no
        geometry, the centre of mass of the joint's body.
        """
        frame = self.model.frames[len(self.model.frames) - 1]
        offset = frame.placement.homogeneous
        if np.linalg.norm(offset[:3, 3]) < 1e-9:
            candidates = [
                g.placement.homogeneous
                for g in self.geometry.geometryObjects
                if g.parentJoint == frame.parentJoint
            ]
            if not candidates:
                candidates = [np.eye(4)]
                candidates[0][:3, 3] = self.model.inertias[frame.parentJoint].lever
            offset = max(candidates, key=lambda m: float(np.linalg.norm(m[:3, 3])))
        return frame.parentJoint, offset

    def tip_path(self, qs: np.ndarray) -> np.ndarray:
        """End-effector positions (k, 3) [m] along joint positions ``qs`` (k, nv)."""
        joint, offset = self.tip()
        points = np.empty((len(qs), 3))
        for i, q in enumerate(qs):
            self._kinematics(q)
            points[i] = (self.data.oMi[joint].homogeneous @ offset)[:3, 3]
        return points

    def extent(self, qs: np.ndarray) -> float:
        """Largest distance of a joint origin or the tip from the world origin [m]."""
        reach = 0.0
        for q in qs:
            self._kinematics(q)
            for placement in self.data.oMi:
                reach = max(reach, float(np.linalg.norm(placement.translation)))
        return max(reach, float(np.max(np.linalg.norm(self.tip_path(qs), axis=1))), 0.1)

    # -- drawing -----------------------------------------------------------------------------
    def draw(
        self,
        vis: Any,
        root: str,
        rgba: Sequence[float] | None = None,
        share_from: str | None = None,
    ) -> list[Node]:
        """Draw the robot under ``root``; ``rgba`` recolours it (a ghost when alpha < 1).

        ``share_from``: the root under which the robot is drawn already, whose meshes a
        recoloured copy reuses (only on a window with ``shares_meshes``: the offline page).
        """
        if not self.has_visuals:
            return self._draw_skeleton(vis, root, rgba or SKELETON_RGBA)
        if rgba is None:
            return self._draw_visuals(vis, root)
        return self._draw_ghost(vis, root, rgba, share_from)

    def _draw_visuals(self, vis: Any, root: str) -> list[Node]:
        from pinocchio.visualize import MeshcatVisualizer

        loader = MeshcatVisualizer(self.model, self.geometry, self.geometry)
        loader.viewer = vis
        loader.viewerVisualGroupName = root
        nodes = []
        for obj in self.geometry.geometryObjects:
            loader.loadViewerGeometryObject(obj, self._pin.GeometryType.VISUAL)
            nodes.append(
                Node(
                    f"{root}/{obj.name}",
                    obj.parentJoint,
                    obj.placement.homogeneous,
                    np.asarray(obj.meshScale, float),
                )
            )
        return nodes

    def _draw_ghost(
        self, vis: Any, root: str, rgba: Sequence[float], share_from: str | None = None
    ) -> list[Node]:
        """Transparent copies; meshes as their triangles (a Collada file keeps its materials),
        or, with ``share_from``, as the robot's own meshes recoloured (scaled as the robot's)."""
        import meshcat.geometry as mg
        from pinocchio.visualize import MeshcatVisualizer
        from pinocchio.visualize.meshcat_visualizer import loadMesh

        from .compact import ShareMesh

        loader = MeshcatVisualizer(self.model, self.geometry, self.geometry)
        material = _material(rgba)
        nodes = []
        for obj in self.geometry.geometryObjects:
            shape = obj.geometry
            scale = np.ones(3)  # a mesh's triangles are loaded already scaled
            path = f"{root}/{obj.name}"
            if hasattr(shape, "num_tris") and share_from is not None:
                source = vis[f"{share_from}/{obj.name}"].path.lower()
                vis.window.send(ShareMesh(vis[path].path.lower(), source, material))
                scale = np.asarray(obj.meshScale, float)
                nodes.append(Node(path, obj.parentJoint, obj.placement.homogeneous, scale))
                continue
            if hasattr(shape, "num_tris"):
                item = loadMesh(shape)
            else:
                item = loader.loadPrimitive(obj)
                scale = np.asarray(obj.meshScale, float)
            if item is None:
                continue
            if isinstance(item, mg.Object):
                vis[path].set_object(item)
            else:
                vis[path].set_object(item, material)
            nodes.append(Node(path, obj.parentJoint, obj.placement.homogeneous, scale))
        return nodes

    def _draw_skeleton(self, vis: Any, root: str, rgba: Sequence[float]) -> list[Node]:
        """Balls at the joints, rods between them, triads on the joint frames."""
        import meshcat.geometry as mg

        model = self.model
        tip_joint, tip_offset = self.tip()
        ends: dict[int, list[tuple[str, np.ndarray]]] = {j: [] for j in range(model.njoints)}
        for child in range(1, model.njoints):
            ends[model.parents[child]].append(
                (model.names[child], model.jointPlacements[child].translation.copy())
            )
        ends[tip_joint].append(("tip", tip_offset[:3, 3].copy()))
        length = sum(float(np.linalg.norm(p)) for pairs in ends.values() for _, p in pairs)
        radius = max(0.01, 0.025 * length)
        material = _material(rgba)
        nodes = []
        for joint in range(model.njoints):
            name = model.names[joint]
            if joint > 0:
                path = f"{root}/skeleton/{name}"
                vis[path].set_object(mg.Sphere(radius), material)
                nodes.append(Node(path, joint, np.eye(4), np.ones(3)))
                path = f"{root}/skeleton/{name}_axes"
                vis[path].set_object(mg.triad(4 * radius))
                nodes.append(Node(path, joint, np.eye(4), np.ones(3)))
            for end, point in ends[joint]:
                span = float(np.linalg.norm(point))
                if span < 1e-9:
                    continue
                path = f"{root}/skeleton/{name}_to_{end}"
                vis[path].set_object(mg.Cylinder(span, 0.5 * radius), material)
                nodes.append(Node(path, joint, _rod(point), np.ones(3)))
        return nodes


def _material(rgba: Sequence[float]):
    import meshcat.geometry as mg

    red, green, blue, alpha = (float(x) for x in rgba)
    color = int(red * 255) * 65536 + int(green * 255) * 256 + int(blue * 255)
    if alpha < 1.0:
        return mg.MeshPhongMaterial(color=color, transparent=True, opacity=alpha)
    return mg.MeshPhongMaterial(color=color)


def _rod(point: np.ndarray) -> np.ndarray:
    """Placement of a Y-axis cylinder (three.js) centred between the origin and ``point``."""
    axis = point / np.linalg.norm(point)
    y = np.array([0.0, 1.0, 0.0])
    cross, dot = np.cross(y, axis), float(y @ axis)
    if np.linalg.norm(cross) < 1e-12:
        rotation = np.eye(3) if dot > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        skew = np.array(
            [[0, -cross[2], cross[1]], [cross[2], 0, -cross[0]], [-cross[1], cross[0], 0]]
        )
        rotation = np.eye(3) + skew + skew @ skew / (1.0 + dot)
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, point / 2
    return matrix
