"""The arm in viser's scene: one frame per body, its visual geoms as meshes under it.

Built once from the MjModel (mesh vertices and faces, primitive shapes through
trimesh, colours from materials); each update moves only the body frames, from
``MjData.xpos`` / ``xquat``, inside one ``server.atomic()`` batch. The ghost target
frame and the manipulability ellipsoid match the desktop viewer's markers
(:mod:`teleop.hud`).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import trimesh
import viser

from controller import Robot

from ..camera import workspace_camera
from ..hud import ELLIPSOID_SCALE, FRAME_LENGTH, cond_color

VISUAL_GROUPS = (0, 1, 2)
"""Geom groups drawn (Menagerie puts collision geoms in group 3)."""
G = mujoco.mjtGeom


def geom_mesh(model: mujoco.MjModel, geom_id: int) -> trimesh.Trimesh | None:
    """The geom's surface in its own frame [m], or None for planes and unknown types."""
    kind = int(model.geom_type[geom_id])
    size = model.geom_size[geom_id]
    if kind == G.mjGEOM_MESH:
        mesh_id = int(model.geom_dataid[geom_id])
        v0, nv = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
        f0, nf = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
        return trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf], process=False
        )
    if kind == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == G.mjGEOM_ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        sphere.apply_scale(size)
        return sphere
    if kind == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0])
    if kind == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1])
    return None


def geom_rgba(model: mujoco.MjModel, geom_id: int) -> np.ndarray:
    """The geom's colour: its material's if it has one, else its own (RGBA in 0..1)."""
    mat = int(model.geom_matid[geom_id])
    return model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom_id]


VIEW_DISTANCE = 0.55
"""Camera distance as a fraction of the desktop viewer's (viser's wider 75 deg field)."""


def camera_pose(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) [m]: the desktop viewer's workspace camera, closer in."""
    cam = workspace_camera(robot)
    az, el = math.radians(cam.azimuth), math.radians(cam.elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    look_at = np.array(cam.lookat, float)
    return look_at - VIEW_DISTANCE * cam.distance * forward, look_at


class ArmScene:
    """The robot's visual geoms, the target frame and the ellipsoid in a viser scene."""

    def __init__(self, server: viser.ViserServer, robot: Robot):
        self.server = server
        self.robot = robot
        model = robot.model
        scene = server.scene
        scene.set_up_direction("+z")
        self.bodies: list[tuple[int, viser.FrameHandle]] = []
        by_body: dict[int, list[int]] = {}
        for g in range(model.ngeom):
            if int(model.geom_group[g]) in VISUAL_GROUPS and geom_rgba(model, g)[3] > 0:
                by_body.setdefault(int(model.geom_bodyid[g]), []).append(g)
        self.n_meshes = 0
        for body, geoms in sorted(by_body.items()):
            frame = scene.add_frame(f"/robot/body{body}", show_axes=False)
            self.bodies.append((body, frame))
            for g in geoms:
                self._add_geom(f"/robot/body{body}/geom{g}", g)
        self.target = scene.add_frame(
            "/target", axes_length=FRAME_LENGTH, axes_radius=0.004, origin_radius=0.006
        )
        unit = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        self.ellipsoid = scene.add_mesh_simple(
            "/ellipsoid",
            unit.vertices,
            unit.faces,
            color=(0, 200, 40),
            opacity=0.35,
            cast_shadow=False,
            receive_shadow=False,
        )

    def _add_geom(self, name: str, g: int) -> None:
        model = self.robot.model
        rgba = geom_rgba(model, g)
        pos, quat = model.geom_pos[g], model.geom_quat[g]
        if int(model.geom_type[g]) == G.mjGEOM_PLANE:
            self.server.scene.add_grid(
                name, width=4.0, height=4.0, cell_size=0.1, section_size=0.5, position=pos,
                wxyz=quat, plane_color=(235, 235, 235), plane_opacity=1.0,
            )  # fmt: skip
            return
        mesh = geom_mesh(model, g)
        if mesh is None:
            return
        self.server.scene.add_mesh_simple(
            name,
            np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.uint32),
            color=tuple(int(255 * c) for c in rgba[:3]),
            opacity=None if rgba[3] >= 1.0 else float(rgba[3]),
            position=pos,
            wxyz=quat,
        )
        self.n_meshes += 1

    def update(self, data: mujoco.MjData, T_world_target, jacp: np.ndarray, cond: float) -> None:
        """Move the bodies to ``data``'s poses and redraw the markers (one batch)."""
        U, sigma, _ = np.linalg.svd(jacp)
        if np.linalg.det(U) < 0:
            U[:, 2] *= -1
        quat_U = np.zeros(4)
        mujoco.mju_mat2Quat(quat_U, U.ravel())
        rgba = cond_color(cond)
        p_tcp = data.site_xpos[self.robot.tcp_site_id]
        wxyz_xyz = T_world_target.wxyz_xyz
        with self.server.atomic():
            for body, frame in self.bodies:
                frame.position = data.xpos[body]
                frame.wxyz = data.xquat[body]
            self.target.position = wxyz_xyz[4:]
            self.target.wxyz = wxyz_xyz[:4]
            self.ellipsoid.position = p_tcp
            self.ellipsoid.wxyz = quat_U
            self.ellipsoid.scale = tuple(np.maximum(ELLIPSOID_SCALE * sigma, 1e-3))
            self.ellipsoid.color = tuple(int(255 * c) for c in rgba[:3])
