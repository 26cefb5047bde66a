"""The MLS-MPM solver's Taichi fields and kernels (``pinsa.dough.mpm``: the model and units).

Kept apart from ``pinsa.dough.mpm`` because Taichi reads the kernels' type annotations at
definition time, so this module must not use ``from __future__ import annotations``; it is
imported only when a solver is first built (taichi present and initialised).

One substep (Hu et al. 2018, MLS-MPM with APIC transfer, quadratic B-splines):

    P2G   b <- A b A^T with A = I + dt C (b: the elastic left Cauchy-Green tensor F_e F_e^T);
          eps = log(b) / 2 (Hencky strain); von Mises return mapping: the deviator of eps
          scaled back towards yield, the share ``ret`` of the way a step (1: at once,
          rate-independent; less: viscoplastic relaxation); b <- exp(2 eps); Kirchhoff stress
          2 mu eps + lam tr(eps) I
          (Hencky elasticity, the law the return mapping is exact for) plus the viscous
          eta J (C + C^T); scatter mass and momentum (with the stress's impulse)
    grid  v = p / m, damped by ``keep`` while the dough settles; gravity; the hand (a moving
          height-field collider), the board (Coulomb friction), the walls (slip)
    G2P   gather v and C, advect, mark the 2 mm cells where a particle's top met the hand

Why b and matrix series instead of an SVD of F: ``log(b)`` is ``2 artanh(Y)`` with
``Y = (b - I)(b + I)^-1``, its odd powers to ``Y^9`` (error < 2e-5 where ``|b - I|_F <= 0.6``,
i.e. elastic stretches within 0.4 to 1.6), and ``exp(2 eps)`` is ``exp(eps / 2)^4`` with a 5th
order Taylor series: a few 3x3 products, ten times faster than Taichi's 3x3 SVD on a CPU. The
return mapping on the eigenvalues of ``eps`` (the log singular values of F_e, PlasticineLab's)
and on the matrix ``eps`` are the same map, as both functions are isotropic. Where
``|b - I|_F > 0.6`` (a hard knock) the exact path runs instead: the SVD of b (symmetric positive
definite, so its eigen decomposition).

On one CPU thread every loop is serialized (``serial``): Taichi then demotes the scatter's
atomic adds to plain ones, 18 times faster than a single thread's atomics.
"""

from typing import Any

GRAVITY_M_S2 = 9.81
#: Grid nodes beyond the board and the walls (``pinsa.dough.mpm._PAD``).
PAD = 3
#: Beyond this Frobenius norm of b - I the series give way to the exact eigen path.
SERIES_LIMIT = 0.6


def build_solver(ti: Any, grid: Any, cap: int, serial: bool) -> Any:
    """The solver's fields and kernels for ``grid`` (``pinsa.dough.mpm._Grid``).

    Args:
        ti: the initialised ``taichi`` module.
        grid: the MPM grid's layout.
        cap: particles the fields hold.
        serial: serialize every loop (one CPU thread; see the module docstring).
    """
    dx = grid.dx_m
    inv_dx = 1.0 / dx
    nx, ny, nz = grid.shape
    fny, fnx = grid.fine_shape
    lo = grid.lo_m
    pad = PAD
    fine_cell = grid.fine_cell_m
    flo = grid.fine_lo_m

    @ti.func
    def log_spd(b):  # log(b) = 2 artanh(Y), Y = (b - I)(b + I)^-1: odd powers to Y^9
        I3 = ti.Matrix.identity(ti.f32, 3)
        Y = (b - I3) @ (b + I3).inverse()
        Y2 = Y @ Y
        Y3 = Y2 @ Y
        Y5 = Y3 @ Y2
        Y7 = Y5 @ Y2
        return 2.0 * (Y + Y3 / 3.0 + Y5 / 5.0 + Y7 / 7.0 + Y7 @ Y2 / 9.0)

    @ti.func
    def exp_sym(X):  # exp(X) = exp(X / 4)^4, the quarter by Taylor to 5th order
        I3 = ti.Matrix.identity(ti.f32, 3)
        Q = 0.25 * X
        Q2 = Q @ Q
        Q3 = Q2 @ Q
        E = I3 + Q + Q2 / 2.0 + Q3 / 6.0 + Q2 @ Q2 / 24.0 + Q3 @ Q2 / 120.0
        E2 = E @ E
        return E2 @ E2

    @ti.data_oriented
    class Solver:
        def __init__(self) -> None:
            self.cap = cap
            self.x = ti.Vector.field(3, ti.f32, cap)
            self.v = ti.Vector.field(3, ti.f32, cap)
            self.C = ti.Matrix.field(3, 3, ti.f32, cap)
            self.b = ti.Matrix.field(3, 3, ti.f32, cap)
            self.grid_v = ti.Vector.field(3, ti.f32, (nx, ny, nz))
            self.grid_m = ti.field(ti.f32, (nx, ny, nz))
            # the hand's underside at the bottom of the press, over the MPM nodes' columns and
            # over the 2 mm cells (for the contact patch), and its outward normal per column
            self.hand_s = ti.field(ti.f32, (nx, ny))
            self.hand_n = ti.Vector.field(3, ti.f32, (nx, ny))
            self.fine_s = ti.field(ti.f32, (fny, fnx))
            self.touched = ti.field(ti.i32, (fny, fnx))
            self.box = ti.field(ti.i32, 6)

        @ti.kernel
        def bounds(self, n: ti.i32):
            for d in range(3):
                self.box[d] = 1 << 30
                self.box[3 + d] = -(1 << 30)
            ti.loop_config(serialize=serial)
            for p in range(n):
                g = ti.cast(ti.floor((self.x[p] - ti.Vector(lo)) * inv_dx), ti.i32)
                for d in ti.static(range(3)):
                    ti.atomic_min(self.box[d], g[d])
                    ti.atomic_max(self.box[3 + d], g[d])

        @ti.kernel
        def substep(
            self,
            n: ti.i32,
            i0: ti.i32,
            i1: ti.i32,
            j0: ti.i32,
            j1: ti.i32,
            k1: ti.i32,
            dt: ti.f32,
            p_mass: ti.f32,
            p_vol: ti.f32,
            mu: ti.f32,
            lam: ti.f32,
            yield_pa: ti.f32,
            eta: ti.f32,
            floor_mu: ti.f32,
            hand_on: ti.i32,
            hand_z: ti.f32,
            hand_vz: ti.f32,
            hand_mu: ti.f32,
            top_m: ti.f32,
            keep: ti.f32,
            ret: ti.f32,
        ):
            I3 = ti.Matrix.identity(ti.f32, 3)
            ti.loop_config(serialize=serial)
            for i, j, k in ti.ndrange((i0, i1), (j0, j1), (0, k1)):
                self.grid_v[i, j, k] = ti.Vector.zero(ti.f32, 3)
                self.grid_m[i, j, k] = 0.0
            # P2G: elasto-plastic update of b, stress, scatter
            ti.loop_config(serialize=serial)
            for p in range(n):
                Xp = (self.x[p] - ti.Vector(lo)) * inv_dx
                base = ti.cast(Xp - 0.5, ti.i32)
                fx = Xp - ti.cast(base, ti.f32)
                w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
                Cp = self.C[p]
                A = I3 + dt * Cp
                b = A @ self.b[p] @ A.transpose()
                b = 0.5 * (b + b.transpose())
                D = b - I3
                eps = ti.Matrix.zero(ti.f32, 3, 3)
                exact = D.norm() > SERIES_LIMIT
                Q = I3
                lv = ti.Vector.zero(ti.f32, 3)
                if exact:
                    # b is symmetric positive definite: its SVD is its eigen decomposition
                    U, S, _V = ti.svd(b)
                    Q = U
                    for d in ti.static(range(3)):
                        lv[d] = 0.5 * ti.log(ti.max(S[d, d], 1e-6))
                    eps = (
                        Q
                        @ ti.Matrix([[lv[0], 0.0, 0.0], [0.0, lv[1], 0.0], [0.0, 0.0, lv[2]]])
                        @ Q.transpose()
                    )
                else:
                    eps = 0.5 * log_spd(b)
                tr = eps.trace()
                dev = eps - (tr / 3.0) * I3
                dev_norm = dev.norm() + 1e-12
                dgamma = dev_norm - yield_pa / (2.0 * mu)
                if dgamma > 0.0:
                    # ret < 1: the overstress relaxes at a finite rate (viscoplastic)
                    eps -= (ret * dgamma / dev_norm) * dev
                    if exact:
                        lv2 = Q.transpose() @ eps @ Q  # diagonal in the eigenbasis
                        b = (
                            Q
                            @ ti.Matrix(
                                [
                                    [ti.exp(2.0 * lv2[0, 0]), 0.0, 0.0],
                                    [0.0, ti.exp(2.0 * lv2[1, 1]), 0.0],
                                    [0.0, 0.0, ti.exp(2.0 * lv2[2, 2])],
                                ]
                            )
                            @ Q.transpose()
                        )
                    else:
                        b = exp_sym(2.0 * eps)
                self.b[p] = b
                J = ti.exp(eps.trace())
                tau = 2.0 * mu * eps + lam * eps.trace() * I3 + eta * J * (Cp + Cp.transpose())
                stress = (-dt * p_vol * 4.0 * inv_dx * inv_dx) * tau
                affine = stress + p_mass * Cp
                vp = self.v[p]
                for a, bb, c in ti.static(ti.ndrange(3, 3, 3)):
                    offset = ti.Vector([a, bb, c])
                    dpos = (ti.cast(offset, ti.f32) - fx) * dx
                    weight = w[a][0] * w[bb][1] * w[c][2]
                    self.grid_v[base + offset] += weight * (p_mass * vp + affine @ dpos)
                    self.grid_m[base + offset] += weight * p_mass
            # grid update: momentum to velocity, gravity, board, walls, hand
            ti.loop_config(serialize=serial)
            for i, j, k in ti.ndrange((i0, i1), (j0, j1), (0, k1)):
                m = self.grid_m[i, j, k]
                if m > 0.0:
                    v = self.grid_v[i, j, k] / m * keep  # keep < 1: the settle's damping
                    v[2] -= dt * GRAVITY_M_S2
                    if hand_on != 0:
                        s = self.hand_s[i, j] + hand_z
                        z = lo[2] + k * dx
                        if z > s:
                            nrm = self.hand_n[i, j]
                            rel = v - ti.Vector([0.0, 0.0, hand_vz])
                            vn = rel.dot(nrm)
                            if vn < 0.0:
                                vt = rel - vn * nrm
                                vt_norm = vt.norm() + 1e-12
                                vt *= ti.max(0.0, 1.0 + hand_mu * vn / vt_norm)
                                v = vt + ti.Vector([0.0, 0.0, hand_vz])
                    if k <= pad and v[2] < 0.0:
                        # the board: no way down, Coulomb friction on the sliding part
                        vn = v[2]
                        vt = ti.Vector([v[0], v[1], 0.0])
                        vt_norm = vt.norm() + 1e-12
                        vt *= ti.max(0.0, 1.0 - floor_mu * (-vn) / vt_norm)
                        v = vt
                    if (i <= pad and v[0] < 0.0) or (i >= nx - 1 - pad and v[0] > 0.0):
                        v[0] = 0.0
                    if (j <= pad and v[1] < 0.0) or (j >= ny - 1 - pad and v[1] > 0.0):
                        v[1] = 0.0
                    if k >= nz - 1 - pad and v[2] > 0.0:
                        v[2] = 0.0
                    self.grid_v[i, j, k] = v
            # G2P: APIC velocity and affine matrix, advect, mark what touched the hand
            ti.loop_config(serialize=serial)
            for p in range(n):
                Xp = (self.x[p] - ti.Vector(lo)) * inv_dx
                base = ti.cast(Xp - 0.5, ti.i32)
                fx = Xp - ti.cast(base, ti.f32)
                w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
                new_v = ti.Vector.zero(ti.f32, 3)
                new_C = ti.Matrix.zero(ti.f32, 3, 3)
                for a, bb, c in ti.static(ti.ndrange(3, 3, 3)):
                    offset = ti.Vector([a, bb, c])
                    dpos = ti.cast(offset, ti.f32) - fx
                    g_v = self.grid_v[base + offset]
                    weight = w[a][0] * w[bb][1] * w[c][2]
                    new_v += weight * g_v
                    new_C += 4.0 * inv_dx * weight * g_v.outer_product(dpos)
                self.v[p] = new_v
                self.C[p] = new_C
                xn = self.x[p] + dt * new_v
                xn[2] = ti.max(xn[2], 0.0)  # rounding never puts dough under the board
                self.x[p] = xn
                if hand_on != 0:
                    r = ti.cast(ti.floor((xn[1] - flo[1]) / fine_cell), ti.i32)
                    q = ti.cast(ti.floor((xn[0] - flo[0]) / fine_cell), ti.i32)
                    # nested: Taichi's `and` does not short-circuit, the look-up must not run
                    if 0 <= r < fny and 0 <= q < fnx:  # noqa: SIM102
                        if xn[2] + top_m >= self.fine_s[r, q] + hand_z:
                            self.touched[r, q] = 1

    return Solver()
