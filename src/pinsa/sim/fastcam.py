"""A fast simulated depth camera: the static scene rendered once, the dough rasterised per frame.

``FastSimCamera`` is ``SimCamera`` (same noise model, same generator, same fault hooks, same
``Frame``) with a cheaper ``render_exact``. Only the dough changes between scans (the arm is at
Home for every scan), so:

1. On ``connect`` MuJoCo renders the scene as it is then (a station connects its camera with
   the arm at Home) with the dough hfield flattened to zero: board, markers, table, clutter,
   arm. The exact depth and the colour image are kept, with the scene state they were rendered
   in (``scene_key``).
2. Per frame, the dough hfield's faces are rasterised in numpy as MuJoCo draws them
   (``mjr_uploadHField``): vertices at the cell centres, each cell split along the diagonal from
   (row r, column c) to (r + 1, c + 1), and the four side walls (``hfield_mesh``). Faces whose
   corners are all zero are left out (the static render has them) and so are back faces. Each
   face covers the pixel centres inside it (2D edge functions; a centre on a shared edge goes
   to both neighbours, whose depths agree there); its depth there is the exact intersection of
   that pixel's ray (``intrinsics`` and the camera's pose) with the face's plane. A z-buffer
   over the faces, then the minimum with the static depth, gives the frame's depth.
3. In the colour image (the IR image's source) the dough is lit flat per face as MuJoCo's
   fixed-function lighting does: material colour times (the lights' ambient + their diffuse
   times the cosine to each directional light and to the headlight), clamped. Specular terms
   are left out (the station's lights have none) and so are spot and point lights (it has
   none). MuJoCo multisamples its colour image and this does not, so at creases and along the
   dough's outline the grey differs by tens of levels in places (MuJoCo blends neighbouring
   facets); the markers, away from the dough, are the static render's pixels.

When the scene differs from the static render in anything but the dough (the arm away from
where it stood, a moved geom, another colour: ``scene_key``), the frame is MuJoCo's full render
(``SimCamera.render_exact``), counted in ``fallback_frames``: a scan with the arm out of Home is
rare (the loop scans at Home), so the static part is not re-rendered for it.

Example:
    >>> import dataclasses
    >>> import numpy as np
    >>> from pinsa.config import StationConfig
    >>> from pinsa.sim.station import build_sim_station
    >>> cfg = StationConfig()
    >>> cfg = cfg.replace(camera=dataclasses.replace(cfg.camera, renderer="fast"))
    >>> type(build_sim_station(cfg, np.random.default_rng(0)).camera).__name__
    'FastSimCamera'
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from pinsa.errors import HardwareError
from pinsa.sim.camera import SimCamera
from pinsa.sim.scene import SimScene

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Barycentric slack for a pixel centre on a triangle's edge: both neighbours take it (their
#: depths agree there), so no pixel falls through a crack between them.
EDGE_SLACK = 1e-9


def scene_key(scene: SimScene) -> tuple[NDArray[np.generic], ...]:
    """Everything a MuJoCo render of the scene depends on except the dough heights.

    Poses come from ``data`` (what ``mjv_updateScene`` reads), looks from ``model``.
    """
    m, d = scene.model, scene.data
    return tuple(
        np.array(a, copy=True)
        for a in (
            d.qpos,
            d.geom_xpos,
            d.geom_xmat,
            d.cam_xpos,
            d.cam_xmat,
            d.light_xpos,
            d.light_xdir,
            m.geom_rgba,
            m.geom_size,
            m.geom_matid,
            m.geom_group,
            m.mat_rgba,
            m.mat_emission,
            m.tex_data,
            m.light_active,
            m.light_ambient,
            m.light_diffuse,
            m.hfield_size,
            m.vis.headlight.ambient,
            m.vis.headlight.diffuse,
        )
    )


def _same_key(a: tuple[NDArray[np.generic], ...], b: tuple[NDArray[np.generic], ...]) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@dataclass(frozen=True, eq=False)
class StaticView:
    """The scene rendered once without the dough, and what the per-frame dough render needs.

    Attributes:
        depth_m: (H, W) exact z-depth of the static scene, float32.
        rgb: (H, W, 3) colour image of the static scene.
        key: the scene state it was rendered in (``scene_key``).
        T_camera_local: the dough hfield's frame in the OpenCV camera frame.
        ambient: (3,) summed ambient light (headlight and lights).
        light_dirs_cam: (L, 3) unit directions towards each directional light and the headlight,
            camera frame.
        light_diffuse: (L, 3) their diffuse colours.
    """

    depth_m: NDArray[np.float32]
    rgb: NDArray[np.uint8]
    key: tuple[NDArray[np.generic], ...]
    T_camera_local: F64
    ambient: F64
    light_dirs_cam: F64
    light_diffuse: F64


class FastSimCamera(SimCamera):
    """``SimCamera`` with the dough rasterised in numpy over a static render (module docstring).

    Takes ``SimCamera``'s arguments; ``[camera] renderer = "fast"`` picks it.

    Attributes:
        fast_frames: frames rendered the fast way.
        fallback_frames: frames MuJoCo rendered because the scene differed from the static one.
    """

    _static: StaticView | None = None
    fast_frames: int = 0
    fallback_frames: int = 0

    def _connect(self) -> None:
        super()._connect()
        self._static = self._render_static()

    def _close(self) -> None:
        self._static = None
        super()._close()

    def _render_static(self) -> StaticView:
        """MuJoCo's render of the scene now with the dough hfield all zero."""
        scene = self.scene
        m, d = scene.model, scene.data
        adr = int(m.hfield_adr[scene.hfield_id])
        n = int(m.hfield_nrow[scene.hfield_id] * m.hfield_ncol[scene.hfield_id])
        saved = np.array(m.hfield_data[adr : adr + n], copy=True)
        m.hfield_data[adr : adr + n] = 0.0
        try:
            self._uploaded_version = -1  # upload the flat field
            depth, rgb = SimCamera.render_exact(self)
        finally:
            m.hfield_data[adr : adr + n] = saved
            self._uploaded_version = -1  # the GL context holds the flat field, not the dough
        R_mj = np.array(d.cam_xmat[scene.camera_id], dtype=float).reshape(3, 3)
        # MuJoCo cameras look along -z with +y up: OpenCV's axes are x, -y, -z of MuJoCo's.
        R_world_camera = R_mj * [1.0, -1.0, -1.0]
        T_world_camera = np.eye(4)
        T_world_camera[:3, :3] = R_world_camera
        T_world_camera[:3, 3] = d.cam_xpos[scene.camera_id]
        g = scene.dough_geom_id
        T_world_local = np.eye(4)
        T_world_local[:3, :3] = np.asarray(d.geom_xmat[g], dtype=float).reshape(3, 3)
        T_world_local[:3, 3] = d.geom_xpos[g]
        T_camera_world = np.linalg.inv(T_world_camera)
        ambient = np.zeros(3)
        dirs, diffuse = [], []
        head = m.vis.headlight
        if head.active:
            ambient += head.ambient
            dirs.append([0.0, 0.0, -1.0])  # from the camera, along its optical axis
            diffuse.append(np.array(head.diffuse, dtype=float))
        for k in range(m.nlight):
            if not m.light_active[k]:
                continue
            ambient += m.light_ambient[k]
            if int(m.light_type[k]) == int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL):
                to_light = -np.asarray(d.light_xdir[k], dtype=float)
                dirs.append(T_camera_world[:3, :3] @ (to_light / np.linalg.norm(to_light)))
                diffuse.append(np.array(m.light_diffuse[k], dtype=float))
        return StaticView(
            depth_m=depth,
            rgb=rgb,
            key=scene_key(scene),
            T_camera_local=T_camera_world @ T_world_local,
            ambient=ambient,
            light_dirs_cam=np.array(dirs, dtype=float).reshape(-1, 3),
            light_diffuse=np.array(diffuse, dtype=float).reshape(-1, 3),
        )

    def render_exact(self) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:
        """Noise-free z-depth and RGB of the scene now: static render plus rasterised dough.

        Falls back to MuJoCo's full render when the scene differs from the static one.

        Raises:
            HardwareError: the camera is not connected.
        """
        static = self._static
        if self._renderer is None or static is None:
            raise HardwareError("FastSimCamera: render before connect()")
        if not _same_key(static.key, scene_key(self.scene)):
            self.fallback_frames += 1
            return SimCamera.render_exact(self)
        self.fast_frames += 1
        depth = static.depth_m.copy()
        rgb = static.rgb.copy()
        pix, z_m, colour = self._dough_pixels(static)
        if pix.size:
            flat_depth = depth.reshape(-1)
            nearer = z_m < flat_depth[pix]
            flat_depth[pix[nearer]] = z_m[nearer]
            rgb.reshape(-1, 3)[pix[nearer]] = colour[nearer]
        return depth, rgb

    def _dough_pixels(self, static: StaticView) -> tuple[I64, F64, NDArray[np.uint8]]:
        """The pixels the dough covers: flat indices, z-depth (nearest triangle) and colour."""
        empty = (np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3), np.uint8))
        verts_local, faces, normals_local = hfield_mesh(self.scene)
        R, t = static.T_camera_local[:3, :3], static.T_camera_local[:3, 3]
        P = verts_local @ R.T + t  # camera frame
        n = normals_local @ R.T
        i0, i1, i2 = faces[:, 0], faces[:, 1], faces[:, 2]
        offset = np.einsum("ij,ij->i", n, P[i0])  # each face's plane: n . p = offset
        ahead = P[:, 2] > 0.0
        # front faces only (the camera on the outer side), every corner in front of the camera
        keep = (offset < 0.0) & ahead[i0] & ahead[i1] & ahead[i2]
        if not keep.any():
            return empty
        n, offset, i0, i1, i2 = n[keep], offset[keep], i0[keep], i1[keep], i2[keep]
        K = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = P[:, 0] / P[:, 2] * K.fx + K.cx
            v = P[:, 1] / P[:, 2] * K.fy + K.cy
        ua, ub, uc, va, vb, vc = u[i0], u[i1], u[i2], v[i0], v[i1], v[i2]
        area = (ub - ua) * (vc - va) - (vb - va) * (uc - ua)
        seen = area != 0.0  # a face seen edge-on (or a wall's empty half) covers nothing
        if not seen.all():
            n, offset, area = n[seen], offset[seen], area[seen]
            ua, ub, uc, va, vb, vc = ua[seen], ub[seen], uc[seen], va[seen], vb[seen], vc[seen]
        u_lo = np.maximum(np.ceil(np.minimum(np.minimum(ua, ub), uc)), 0).astype(np.int64)
        v_lo = np.maximum(np.ceil(np.minimum(np.minimum(va, vb), vc)), 0).astype(np.int64)
        u_hi = np.minimum(np.floor(np.maximum(np.maximum(ua, ub), uc)), K.width - 1)
        v_hi = np.minimum(np.floor(np.maximum(np.maximum(va, vb), vc)), K.height - 1)
        span_u = np.maximum(u_hi.astype(np.int64) - u_lo + 1, 0)
        span_v = np.maximum(v_hi.astype(np.int64) - v_lo + 1, 0)
        counts = span_u * span_v
        total = int(counts.sum())
        if total == 0:
            return empty
        # every (face, pixel centre in its bounding box) pair
        face = np.repeat(np.arange(len(counts)), counts)
        k = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        width = span_u[face]
        px = u_lo[face] + k % width
        py = v_lo[face] + k // width
        # barycentric weights from the 2D edge functions (b-c, c-a, a-b), linear in the pixel
        inside = np.ones(total, dtype=bool)
        edges = (((ub, vb), (uc, vc)), ((uc, vc), (ua, va)), ((ua, va), (ub, vb)))
        for (xa, ya), (xb, yb) in edges:
            cu, cv = -(yb - ya) / area, (xb - xa) / area
            c0 = -(cu * xa + cv * ya)
            inside &= cu[face] * px + cv[face] * py + c0[face] >= -EDGE_SLACK
        face, px, py = face[inside], px[inside], py[inside]
        if face.size == 0:
            return empty
        # 1 / z-depth is linear in the pixel: n . (x / z, y / z, 1) / offset along the ray
        bx, by = n[:, 0] / (K.fx * offset), n[:, 1] / (K.fy * offset)
        b0 = (n[:, 2] - n[:, 0] * K.cx / K.fx - n[:, 1] * K.cy / K.fy) / offset
        inv_z = bx[face] * px + by[face] * py + b0[face]
        # z-buffer: the nearest face per pixel (largest 1 / z), in the faces' pixel box
        x0, y0 = int(px.min()), int(py.min())
        box_w = int(px.max()) - x0 + 1
        local = (py - y0) * box_w + (px - x0)
        best = np.zeros((int(py.max()) - y0 + 1) * box_w)
        np.maximum.at(best, local, inv_z)
        win = inv_z == best[local]
        face, px, py, inv_z = face[win], px[win], py[win], inv_z[win]
        colour = _shade(static, n, self._dough_rgba())
        return py * K.width + px, 1.0 / inv_z, colour[face]

    def _dough_rgba(self) -> F64:
        m = self.scene.model
        g = self.scene.dough_geom_id
        mat = int(m.geom_matid[g])
        return np.asarray(m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g], dtype=float)


def _shade(static: StaticView, normals_cam: F64, rgba: F64) -> NDArray[np.uint8]:
    """Flat fixed-function lighting per face: rgb * (ambient + diffuse * cos), clamped."""
    length = np.sqrt(np.einsum("ij,ij->i", normals_cam, normals_cam))
    cos = np.maximum((normals_cam @ static.light_dirs_cam.T) / length[:, None], 0.0)  # (T, L)
    light = static.ambient + cos @ static.light_diffuse  # (T, 3)
    rgb = np.clip(rgba[:3] * light, 0.0, 1.0)
    return np.rint(rgb * 255.0).astype(np.uint8)


def hfield_mesh(scene: SimScene) -> tuple[F64, I64, F64]:
    """The dough hfield's faces that rise above zero, as MuJoCo draws them, in its local frame.

    MuJoCo (``mjr_uploadHField``) puts vertex (row r, column c) at
    ``x = sx (2 c / (ncol - 1) - 1)``, ``y = sy (2 r / (nrow - 1) - 1)``, ``z = data * sz`` and
    splits each cell along its (r, c)-(r + 1, c + 1) diagonal; the side walls run from
    ``-base`` up to the edge vertices. Only what lies above z = 0 is returned (a face with a
    raised corner, the part of a wall above zero): the rest is the flat field of the static
    render.

    Args:
        scene: the station scene (its dough hfield, as the renderer would upload it).

    Returns:
        (V, 3) vertices, (T, 3) faces (vertex indices) and (T, 3) outward normals (upward on
        the top; not unit length).
    """
    m = scene.model
    hid = scene.hfield_id
    nr, nc = int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])
    sx, sy, sz, _ = (float(v) for v in m.hfield_size[hid])
    adr = int(m.hfield_adr[hid])
    h = np.asarray(m.hfield_data[adr : adr + nr * nc], dtype=np.float64).reshape(nr, nc) * sz
    xs = sx * (2.0 * np.arange(nc) / (nc - 1) - 1.0)
    ys = sy * (2.0 * np.arange(nr) / (nr - 1) - 1.0)
    rows, cols = np.nonzero(h > 0.0)
    if rows.size == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3))
    # the cells that may touch a raised vertex: the bounding box of those, one cell wider
    r0, r1 = max(int(rows.min()) - 1, 0), min(int(rows.max()) + 1, nr - 1)
    c0, c1 = max(int(cols.min()) - 1, 0), min(int(cols.max()) + 1, nc - 1)
    hb = h[r0 : r1 + 1, c0 : c1 + 1]
    w = c1 - c0 + 1
    X, Y = np.meshgrid(xs[c0 : c1 + 1], ys[r0 : r1 + 1])
    verts = [np.stack([X.ravel(), Y.ravel(), hb.ravel()], axis=1)]
    h00, hx, hy, hxy = (a.ravel() for a in (hb[:-1, :-1], hb[:-1, 1:], hb[1:, :-1], hb[1:, 1:]))
    ri, ci = np.divmod(np.arange(h00.size), w - 1)
    v00 = ri * w + ci
    vx, vy, vxy = v00 + 1, v00 + w, v00 + w + 1
    dx = (X[:-1, 1:] - X[:-1, :-1]).ravel()
    dy = (Y[1:, :-1] - Y[:-1, :-1]).ravel()
    # (00, x, xy) and (00, xy, y): the cross products of their edges (upward)
    n_b = np.stack([-(hx - h00) * dy, dx * (hx - hxy), dx * dy], axis=1)
    n_a = np.stack([dy * (hy - hxy), -dx * (hy - h00), dx * dy], axis=1)
    up_b = (h00 > 0) | (hx > 0) | (hxy > 0)
    up_a = (h00 > 0) | (hxy > 0) | (hy > 0)
    faces = [np.stack([v00, vx, vxy], axis=1)[up_b], np.stack([v00, vxy, vy], axis=1)[up_a]]
    normals = [n_b[up_b], n_a[up_a]]
    n_verts = len(verts[0])
    for wall_verts, wall_faces, wall_normals in _walls(h, xs, ys):
        verts.append(wall_verts)
        faces.append(wall_faces + n_verts)
        normals.append(wall_normals)
        n_verts += len(wall_verts)
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(normals)


def _walls(h: F64, xs: F64, ys: F64) -> list[tuple[F64, I64, F64]]:
    """The side walls' parts above z = 0 where an edge vertex is raised.

    Returns:
        Per wall with a raised vertex: its vertices, faces and normals.
    """
    out = []
    sides = (
        (h[:, 0], ys, 0, xs[0], (-1.0, 0.0, 0.0)),
        (h[:, -1], ys, 0, xs[-1], (1.0, 0.0, 0.0)),
        (h[0, :], xs, 1, ys[0], (0.0, -1.0, 0.0)),
        (h[-1, :], xs, 1, ys[-1], (0.0, 1.0, 0.0)),
    )
    for edge, along, fixed_axis, at, normal in sides:
        seg = np.nonzero((edge[:-1] > 0) | (edge[1:] > 0))[0]
        if seg.size == 0:
            continue
        k = len(seg)
        # per segment: its two foot points at z = 0, then the two edge vertices above them
        s = np.concatenate([along[seg], along[seg + 1], along[seg + 1], along[seg]])
        z = np.concatenate([np.zeros(2 * k), edge[seg + 1], edge[seg]])
        verts = np.empty((4 * k, 3))
        verts[:, fixed_axis] = at
        verts[:, 1 - fixed_axis] = s
        verts[:, 2] = z
        q = np.arange(k)
        q0, q1, q2, q3 = q, q + k, q + 2 * k, q + 3 * k
        faces = np.concatenate([np.stack([q0, q1, q2], 1), np.stack([q0, q2, q3], 1)])
        out.append((verts, faces, np.tile(normal, (2 * k, 1))))
    return out
