"""The car's geometry in Rerun: the visible geoms of a compiled MjModel by body.

Drawn opaque: Rerun does not draw a semi-transparent mesh over other geometry seen from
above (the glass cabin vanished). The wheels sit under the body, so from above their
steer is shown by tyre footprints drawn on the roof (`wheel_tops`).
"""

from __future__ import annotations

import math

import numpy as np

from drift_testbed.viz.rerun.common import GROUND_HALF_M, WHEEL_TOP_LIFT_M, xyzw

GROUND_COLOR = (40, 65, 90)  # plants without a ground plane of their own
GRID_COLOR = (85, 110, 135)
GRID_SPACING_M = 10.0


def log_ground_grid(rec, rr, half: float = GROUND_HALF_M, spacing: float = GRID_SPACING_M,
                    plane: bool = False) -> None:
    """A static 10 m grid on the ground (and, with plane=True, a ground plane under it).

    Drawn as geometry rather than the viewer's LineGrid3D, which the web viewer did not
    draw in most chase-camera screenshots."""
    if plane:
        verts = [[-half, -half, -0.01], [half, -half, -0.01], [half, half, -0.01],
                 [-half, half, -0.01]]
        rec.log("world/ground", rr.Mesh3D(vertex_positions=verts,
                                          triangle_indices=[[0, 1, 2], [0, 2, 3]],
                                          vertex_colors=[GROUND_COLOR] * 4), static=True)
    ticks = np.arange(-half, half + 1e-9, spacing)
    strips = [[[v, -half, 0.0], [v, half, 0.0]] for v in ticks]
    strips += [[[-half, v, 0.0], [half, v, 0.0]] for v in ticks]
    # a width in metres: the viewer converts UI-point widths at a strip's vertices, 500 m
    # away, which makes kilometre-long lines wide near the camera
    rec.log("world/ground_grid", rr.LineStrips3D(strips, colors=[GRID_COLOR], radii=[0.04]),
            static=True)


class CarGeometry:
    """The visible geoms of a compiled MjModel, grouped by the body that carries them."""

    def __init__(self, model):
        # imported here: only MJCF plants have geometry, and mujoco costs 0.5-1.5 s to
        # import (measured) in every sweep worker that records nothing
        import mujoco

        self._mujoco = mujoco
        self.model = model
        g_type = mujoco.mjtGeom
        self.bodies: list[tuple[int, str]] = []  # (body id, entity path), body id > 0
        self.static: list[tuple[str, int]] = []  # world-body geoms
        self.geoms: dict[int, list[int]] = {}
        for g in range(model.ngeom):
            # MuJoCo shows groups 0-2 by default; 3+ are collision proxies here
            if model.geom_group[g] > 2 or self.rgba(g)[3] == 0:
                continue
            if model.geom_type[g] in (g_type.mjGEOM_HFIELD, g_type.mjGEOM_SDF):
                continue
            self.geoms.setdefault(int(model.geom_bodyid[g]), []).append(g)
        for b in sorted(self.geoms):
            if b > 0:
                self.bodies.append((b, f"world/car/{self.body_name(b)}"))
        self.root = 1 if model.nbody > 1 else 0
        # wheel bodies: those (other than the root) that carry a visible cylinder; the
        # largest one is the tyre
        self.wheels: list[tuple[int, str, float, float, np.ndarray]] = []
        for b, geoms in sorted(self.geoms.items()):
            cyl = [g for g in geoms if model.geom_type[g] == g_type.mjGEOM_CYLINDER]
            if b in (0, self.root) or not cyl:
                continue
            tyre = max(cyl, key=lambda g: model.geom_size[g][0])
            self.wheels.append((b, self.body_name(b), float(model.geom_size[tyre][0]),
                                float(model.geom_size[tyre][1]), self._spin_axis(b)))
        self.roof_m = self._roof_height()
        rest = self._mujoco.MjData(model)
        self._mujoco.mj_kinematics(model, rest)
        root_pos = rest.xpos[self.root]
        root_rot = rest.xmat[self.root].reshape(3, 3)
        self.wheel_roof_m = []
        for b, _name, r, hw, _axis in self.wheels:
            x, y, _z = root_rot.T @ (rest.xpos[b] - root_pos)
            self.wheel_roof_m.append(self._roof_height((x, y, r, hw)))

    def _spin_axis(self, b: int) -> np.ndarray:
        """The wheel's hinge axis in its body frame (its rolling direction is normal to it)."""
        m = self.model
        for j in range(m.njnt):
            if m.jnt_bodyid[j] == b and m.jnt_type[j] == self._mujoco.mjtJoint.mjJNT_HINGE:
                return np.array(m.jnt_axis[j], dtype=float)
        return np.array([0.0, 1.0, 0.0])

    def _roof_height(self, around=None) -> float:
        """Top of the root body's visible geoms above its origin; with `around` = (x, y,
        half length, half width) in the root frame, of the geoms over that rectangle only."""
        m = self.model
        top = 0.0
        for g in self.geoms.get(self.root, []):
            rot = np.zeros(9)
            self._mujoco.mju_quat2Mat(rot, m.geom_quat[g])
            rot = rot.reshape(3, 3)
            half = np.abs(rot) @ np.array(m.geom_aabb[g][3:])
            center = m.geom_pos[g] + rot @ np.array(m.geom_aabb[g][:3])
            if around is not None:
                x, y, hx, hy = around
                if abs(center[0] - x) > half[0] + hx or abs(center[1] - y) > half[1] + hy:
                    continue
            top = max(top, float(center[2] + half[2]))
        return top

    def wheel_tops(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(centres (n, 3), quaternions xyzw (n, 4)) of the tyre footprints drawn on the roof:
        at each wheel's x, y, turned with the wheel's steer (its spin is left out)."""
        root_z = float(data.xpos[self.root][2])
        centres, quats = [], []
        for (b, _name, _r, _hw, axis), roof in zip(self.wheels, self.wheel_roof_m, strict=True):
            axle = data.xmat[b].reshape(3, 3) @ axis
            yaw = math.atan2(-axle[0], axle[1])  # rolling direction = axle x z_world
            centres.append([data.xpos[b][0], data.xpos[b][1], root_z + roof + WHEEL_TOP_LIFT_M])
            quats.append([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
        return np.array(centres).reshape(-1, 3), np.array(quats).reshape(-1, 4)

    def body_name(self, b: int) -> str:
        return self.model.body(b).name or f"body_{b}"

    def geom_name(self, g: int) -> str:
        return self.model.geom(g).name or f"geom_{g}"

    def rgba(self, g: int) -> np.ndarray:
        m = self.model
        mat = int(m.geom_matid[g])
        if mat < 0:
            return np.array(m.geom_rgba[g])
        rgba = np.array(m.mat_rgba[mat])
        tex = int(m.mat_texid[mat, int(self._mujoco.mjtTextureRole.mjTEXROLE_RGB)])
        if tex >= 0:
            # a textured material (the checker floor) is drawn in its mean texture colour
            start, n = int(m.tex_adr[tex]), int(m.tex_width[tex] * m.tex_height[tex])
            ch = int(m.tex_nchannel[tex])
            pixels = np.asarray(m.tex_data[start:start + n * ch]).reshape(n, ch)
            rgba[:3] *= pixels[:, :3].mean(axis=0) / 255.0
        return rgba

    def log_static(self, rec, rr) -> None:
        m = self.model
        self.static_paths: list[str] = []
        t = self._mujoco.mjtGeom
        for b, geoms in self.geoms.items():
            base = "world/static" if b == 0 else f"world/car/{self.body_name(b)}"
            for g in geoms:
                path = f"{base}/{self.geom_name(g)}"
                offset = np.zeros(3)
                if b == 0 and m.geom_type[g] == t.mjGEOM_PLANE:
                    path = "world/ground"
                    offset[2] = -0.01  # under the viewer's line grid (drawn at z = 0)
                color = (np.clip(self.rgba(g), 0, 1) * 255).astype(np.uint8)
                color[3] = 255  # opaque (see the module docstring)
                size = np.array(m.geom_size[g], dtype=float)
                shape = self._shape(rr, int(m.geom_type[g]), size, color, g)
                if shape is None:
                    continue
                rec.log(path, rr.Transform3D(translation=m.geom_pos[g] + offset,
                                             quaternion=xyzw(m.geom_quat[g])), static=True)
                rec.log(path, shape, static=True)
                self.static_paths.append(path)

    def log_wheel_tops(self, rec, rr, path: str) -> None:
        """The static part of the tyre footprints (sizes, colour); poses come per frame."""
        if not self.wheels:
            return
        half = [[r, hw, 0.02] for _b, _n, r, hw, _a in self.wheels]
        rec.log(path, rr.Boxes3D(half_sizes=half, colors=[(20, 20, 20)] * len(half),
                                 fill_mode=rr.components.FillMode.Solid), static=True)

    def _shape(self, rr, kind, size, color, g):
        t = self._mujoco.mjtGeom
        solid = rr.components.FillMode.Solid
        if kind == t.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode=solid)
        if kind == t.mjGEOM_CYLINDER:
            return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color],
                                  fill_mode=solid)
        if kind == t.mjGEOM_CAPSULE:
            return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color])
        if kind == t.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode=solid)
        if kind == t.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode=solid)
        if kind == t.mjGEOM_PLANE:
            hx = size[0] if size[0] > 0 else GROUND_HALF_M
            hy = size[1] if size[1] > 0 else GROUND_HALF_M
            verts = [[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]]
            return rr.Mesh3D(vertex_positions=verts, triangle_indices=[[0, 1, 2], [0, 2, 3]],
                             vertex_colors=[color] * 4)
        if kind == t.mjGEOM_MESH:
            m = self.model
            mesh = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
            f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
            return rr.Mesh3D(vertex_positions=m.mesh_vert[v0:v0 + nv],
                             triangle_indices=m.mesh_face[f0:f0 + nf],
                             albedo_factor=color)
        return None


