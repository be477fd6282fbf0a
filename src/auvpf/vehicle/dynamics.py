"""5-DOF rigid-body and hydrodynamic model of an underactuated AUV.

Model (paper eq. 1, Fossen 2021 with roll removed, phi = p = 0)::

    eta' = J(eta) nu
    M nu' + C_RB(nu) nu + [hydrodynamic terms of nu_r] + g(eta) = tau

with eta = [x, y, z, theta, psi] (NED, z down) and nu = [u, v, w, q, r] (body
frame). tau = [tau_u, tau_q, tau_r] enters surge, pitch and yaw only.

The hydrodynamic terms use Prestero's (2001) *combined* coefficients, which
already hold the added-mass Coriolis (Munk) terms; only the rigid-body
Coriolis m(vr - wq), -m ur, m uq is added to them (docs/model.md). The centre of
gravity enters through the restoring moment -z_g W sin(theta) only; its
inertial coupling (m z_g = 0.6 kg m) is neglected.

Ocean current: a current V_c constant in the earth frame acts through the
relative velocity nu_r = nu - nu_c, nu_c = R(eta)^T V_c; the added-mass
force acts on nu_r', with nu_c' = -omega x nu_c for a constant earth current.

Every function is pure and written with :mod:`jax.numpy` on the last axis,
with no Python branching on array values: it runs under ``jax.jit`` and
``jax.vmap``, and on leading batch dimensions as it is.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from auvpf.vehicle.params import VehicleParams

__all__ = ["current_in_body", "eta_dot", "nu_dot", "rk4_step", "state_derivative"]

#: |theta| is kept below pi/2 - THETA_MARGIN so that psi' = r / cos(theta) stays finite [rad]
THETA_MARGIN = 1e-3


def current_in_body(eta: Array, current: Array) -> Array:
    """Body-frame components [u_c, v_c, w_c] of an earth-frame current V_c = R(eta) nu_c."""
    th, ps = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = jnp.cos(th), jnp.sin(th), jnp.cos(ps), jnp.sin(ps)
    vx, vy, vz = current[..., 0], current[..., 1], current[..., 2]
    # R^T with phi = 0 (rows of R are the kinematics below)
    u_c = ct * cp * vx + ct * sp * vy - st * vz
    v_c = -sp * vx + cp * vy
    w_c = st * cp * vx + st * sp * vy + ct * vz
    return jnp.stack([u_c, v_c, w_c], axis=-1)


def eta_dot(eta: Array, nu: Array) -> Array:
    """Kinematics eta' = J(eta) nu (Fossen 2021 eq. 2.18 with phi = 0; paper eq. 3).

    ``x' = u cψ cθ − v sψ + w cψ sθ``, ``y' = u sψ cθ + v cψ + w sψ sθ``,
    ``z' = −u sθ + w cθ``, ``θ' = q``, ``ψ' = r / cθ``.
    """
    th, ps = eta[..., 3], eta[..., 4]
    u, v, w, q, r = (nu[..., i] for i in range(5))
    ct, st, cp, sp = jnp.cos(th), jnp.sin(th), jnp.cos(ps), jnp.sin(ps)
    x_dot = u * cp * ct - v * sp + w * cp * st
    y_dot = u * sp * ct + v * cp + w * sp * st
    z_dot = -u * st + w * ct
    return jnp.stack([x_dot, y_dot, z_dot, q, r / ct], axis=-1)


def nu_dot(
    eta: Array,
    nu: Array,
    tau: Array,
    p: VehicleParams,
    current: Array | None = None,
    mismatch: Array | None = None,
) -> Array:
    """Body accelerations nu' = M^-1 (tau - C_RB nu - hydrodynamics - g) (paper eq. 1).

    Parameters
    ----------
    eta, nu
        Pose [x, y, z, theta, psi] and body velocity [u, v, w, q, r], shape (..., 5).
    tau
        Control [tau_u, tau_q, tau_r] in N and N m, shape (..., 3).
    p
        Vehicle parameters.
    current
        Earth-frame current [V_x, V_y, V_z] in m/s, shape (..., 3); zero if None.
    mismatch
        Model mismatch of the plant, shape (..., 4): ``[d_added, d_damping, d_lift, dB]``:
        every coefficient of the ``[added_mass]``, ``[damping]`` and ``[lift]`` sections
        is multiplied by ``1 + d_section``, and the buoyancy is ``B + dB`` [N]. None is
        the nominal model. Each scaled value is written ``c + c * d`` (and the mass
        matrix's entries and determinants as their nominal value plus a correction); a
        zero mismatch gives the nominal model bit for bit.
    """
    return _nu_dot(eta, nu, tau, p, current, mismatch)


def _nu_dot(
    eta: Array,
    nu: Array,
    tau: Array,
    p: VehicleParams,
    current: Array | None,
    mismatch: Array | None,
) -> Array:
    m = p.mass
    W, B = p.weight, p.buoyancy
    th = eta[..., 3]
    u, v, w, q, r = (nu[..., i] for i in range(5))
    if current is None:
        ur, vr, wr = u, v, w
        du_c = dv_c = dw_c = 0.0
    else:
        nu_c = current_in_body(eta, current)
        uc, vc, wc = nu_c[..., 0], nu_c[..., 1], nu_c[..., 2]
        ur, vr, wr = u - uc, v - vc, w - wc
        # nu_c' = -omega x nu_c, omega = [0, q, r]
        du_c = -(q * wc - r * vc)
        dv_c = -(r * uc)
        dw_c = q * uc
    st, ct = jnp.sin(th), jnp.cos(th)
    if mismatch is None:
        P = p  # every coefficient as the vehicle file gives it
    else:
        P = _Scaled(p, mismatch[..., 0], mismatch[..., 1], mismatch[..., 2])

    # hydrodynamic forces and moments of the relative velocity (Prestero's combined terms)
    X_h = (
        P.X_uu * ur * jnp.abs(ur)
        + P.X_wq * wr * q
        + P.X_qq * q * q
        + P.X_vr * vr * r
        + P.X_rr * r * r
    )
    Y_h = P.Y_vv * vr * jnp.abs(vr) + P.Y_rr * r * jnp.abs(r) + P.Y_uv * ur * vr + P.Y_ur * ur * r
    Z_h = P.Z_ww * wr * jnp.abs(wr) + P.Z_qq * q * jnp.abs(q) + P.Z_uw * ur * wr + P.Z_uq * ur * q
    M_h = P.M_ww * wr * jnp.abs(wr) + P.M_qq * q * jnp.abs(q) + P.M_uw * ur * wr + P.M_uq * ur * q
    N_h = (P.N_vv * vr * jnp.abs(vr) + P.N_rr * r * jnp.abs(r)
           + P.N_uv * ur * vr + P.N_ur * ur * r)  # fmt: skip

    # restoring forces g(eta) (CB at the origin, CG at [0, 0, z_g]), moved to the right side
    net = W - B if mismatch is None else (W - B) - mismatch[..., 3]  # W - (B + dB)
    X_g = -net * st
    Z_g = net * ct
    M_g = -p.z_g * W * st

    # right-hand side: tau - C_RB(nu) nu + hydrodynamics - g + M_A nu_c'
    f_u = tau[..., 0] + m * (v * r - w * q) + X_h + X_g - P.X_udot * du_c
    f_v = -m * u * r + Y_h - P.Y_vdot * dv_c
    f_w = m * u * q + Z_h + Z_g - P.Z_wdot * dw_c
    f_q = tau[..., 1] + M_h + M_g - P.M_wdot * dw_c
    f_r = tau[..., 2] + N_h - P.N_vdot * dv_c

    # M = M_RB + M_A is block diagonal: surge | (sway, yaw) | (heave, pitch)
    if mismatch is None:
        u_dot = f_u / (m - p.X_udot)
        a, b = m - p.Y_vdot, -p.Y_rdot  # sway row:  a v' + b r' = f_v
        c, d = -p.N_vdot, p.I_z - p.N_rdot  # yaw row:   c v' + d r' = f_r
        det_vr = a * d - b * c
        v_dot = (d * f_v - b * f_r) / det_vr
        r_dot = (a * f_r - c * f_v) / det_vr
        a, b = m - p.Z_wdot, -p.Z_qdot  # heave row: a w' + b q' = f_w
        c, d = -p.M_wdot, p.I_y - p.M_qdot  # pitch row: c w' + d q' = f_q
        det_wq = a * d - b * c
        w_dot = (d * f_w - b * f_q) / det_wq
        q_dot = (a * f_q - c * f_w) / det_wq
        return jnp.stack([u_dot, v_dot, w_dot, q_dot, r_dot], axis=-1)
    da = mismatch[..., 0]
    u_dot = f_u / ((m - p.X_udot) + (-p.X_udot) * da)
    v_dot, r_dot = _solve2(m - p.Y_vdot, -p.Y_rdot, -p.N_vdot, p.I_z - p.N_rdot,
                           -p.Y_vdot, -p.Y_rdot, -p.N_vdot, -p.N_rdot, da, f_v, f_r)  # fmt: skip
    w_dot, q_dot = _solve2(m - p.Z_wdot, -p.Z_qdot, -p.M_wdot, p.I_y - p.M_qdot,
                           -p.Z_wdot, -p.Z_qdot, -p.M_wdot, -p.M_qdot, da, f_w, f_q)  # fmt: skip
    return jnp.stack([u_dot, v_dot, w_dot, q_dot, r_dot], axis=-1)


def _solve2(
    a0: float,
    b0: float,
    c0: float,
    d0: float,
    ka: float,
    kb: float,
    kc: float,
    kd: float,
    da: Array,
    f1: Array,
    f2: Array,
) -> tuple[Array, Array]:
    """Solve [a b; c d] [x1 x2]^T = [f1 f2]^T with a = a0 + ka da (and so on).

    The determinant is its nominal value (computed in Python, as the nominal model does)
    plus a correction that is exactly zero when ``da`` is zero.
    """  # fmt: skip
    ea, eb, ec, ed = ka * da, kb * da, kc * da, kd * da
    a, b, c, d = a0 + ea, b0 + eb, c0 + ec, d0 + ed
    det = (a0 * d0 - b0 * c0) + (a0 * ed + ea * d0 + ea * ed - b0 * ec - eb * c0 - eb * ec)
    return (d * f1 - b * f2) / det, (a * f2 - c * f1) / det


class _Scaled:
    """The coefficients of a vehicle with each section scaled by ``1 + d`` (``c + c d``)."""

    def __init__(self, p: VehicleParams, d_added: Array, d_damping: Array, d_lift: Array) -> None:
        from auvpf.vehicle.params import SECTIONS

        for section, d in (("added_mass", d_added), ("damping", d_damping), ("lift", d_lift)):
            for name in SECTIONS[section]:
                c = getattr(p, name)
                setattr(self, name, c + c * d)


def state_derivative(
    x: Array,
    tau: Array,
    p: VehicleParams,
    current: Array | None = None,
    mismatch: Array | None = None,
) -> Array:
    """Derivative of the stacked state x = [eta, nu] (shape (..., 10))."""
    eta, nu = x[..., :5], x[..., 5:]
    return jnp.concatenate([eta_dot(eta, nu), nu_dot(eta, nu, tau, p, current, mismatch)], axis=-1)


def wrap_angle(a: Array) -> Array:
    """Wrap an angle to (-pi, pi]."""
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)


def rk4_step(
    eta: Array,
    nu: Array,
    tau: Array,
    p: VehicleParams,
    dt: float,
    current: Array | None = None,
    substeps: int = 1,
    mismatch: Array | None = None,
) -> tuple[Array, Array]:
    """Advance (eta, nu) by ``dt`` seconds with classical RK4, tau held constant.

    ``substeps`` RK4 steps of ``dt / substeps`` are taken (an integer, unrolled).
    After the step psi is wrapped to (-pi, pi] and theta is kept inside
    (-pi/2, pi/2) (docs/model.md). ``mismatch`` is :func:`nu_dot`'s (None: the nominal model).
    """
    if mismatch is not None:
        # XLA compiles the nominal model's constant coefficients differently from traced
        # ones (a division by a constant becomes a multiplication by its reciprocal, fused
        # differently), so a zero mismatch selects the nominal step itself: bit for bit
        nominal = rk4_step(eta, nu, tau, p, dt, current, substeps)
        scaled = _rk4(eta, nu, tau, p, dt, current, substeps, mismatch)
        zero = jnp.all(mismatch == 0.0, axis=-1, keepdims=True)
        return jnp.where(zero, nominal[0], scaled[0]), jnp.where(zero, nominal[1], scaled[1])
    return _rk4(eta, nu, tau, p, dt, current, substeps, None)


def _rk4(
    eta: Array,
    nu: Array,
    tau: Array,
    p: VehicleParams,
    dt: float,
    current: Array | None,
    substeps: int,
    mismatch: Array | None,
) -> tuple[Array, Array]:
    h = dt / substeps
    x = jnp.concatenate([eta, nu], axis=-1)
    for _ in range(substeps):
        k1 = state_derivative(x, tau, p, current, mismatch)
        k2 = state_derivative(x + 0.5 * h * k1, tau, p, current, mismatch)
        k3 = state_derivative(x + 0.5 * h * k2, tau, p, current, mismatch)
        k4 = state_derivative(x + h * k3, tau, p, current, mismatch)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    th_lim = jnp.pi / 2 - THETA_MARGIN
    eta_new = jnp.concatenate(
        [
            x[..., :3],
            jnp.clip(x[..., 3:4], -th_lim, th_lim),
            wrap_angle(x[..., 4:5]),
        ],
        axis=-1,
    )
    return eta_new, x[..., 5:]
