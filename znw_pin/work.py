"""Per-link work from the Newton-Euler joint wrenches of ``pin.rnea`` (thesis Sec. 3.2).

After ``pin.rnea(model, data, q, q̇, q̈)``, ``data.f[i]`` is the spatial force that body i's parent
exerts on it through joint i (local frame i, gravity included), and ``data.v[i]`` the body's spatial
velocity. The wrenches acting on body (link) i are

* from its parent, through joint i: ``f_i`` — split into the actuator torque along the joint axis,
  ``S_i·τ_i`` (τ_i = S_iᵀ f_i), and the reaction (constraint) part ``f_i − S_i τ_i``;
* from each child c, through joint c: ``−f_c`` — again split into the reaction of actuator c
  (``−S_c τ_c``) and the constraint part;
* gravity: ``m_i g`` at its centre of mass.

Their powers (wrench · velocity of link i) integrate to W_A (actuators), W_R (reactions) and W_G
(gravity); by the work-energy principle W_A + W_R + W_G = ΔKE_i (eq. 3.50-3.51). A "link" is a
Pinocchio body, i.e. a URDF link with the links fixed to it merged (the 2R arms' tip mass M is part
of link 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

__all__ = ["LinkWork", "link_powers", "link_work"]


@dataclass(frozen=True)
class LinkWork:
    """Work done on each link along a trajectory, J; arrays of shape (len(t), n_links).

    Attributes:
        t: Sample times, s.
        actuator: Work of actuator torques/forces on the link (its own and the reaction of its children's), J.
        reaction: Work of the joint constraint (reaction) forces/torques, J.
        gravity: Work of gravity, J.
        net: actuator + reaction + gravity, J.
        kinetic_energy: Kinetic energy of each link, J.
    """

    t: np.ndarray
    actuator: np.ndarray
    reaction: np.ndarray
    gravity: np.ndarray
    net: np.ndarray
    kinetic_energy: np.ndarray


def _batch_powers(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                  a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Powers (W) on each link at K samples, shape (K, n_links) each: (actuator, reaction, gravity,
    kinetic energy in J). One ``pin.rnea`` and one position-only ``pin.forwardKinematics`` per sample;
    the wrench and velocity algebra over all samples at once (the per-sample products regrouped by
    ``einsum``: the same values to rounding, 1e-15 relative on the arms measured)."""
    K = q.shape[0]
    nb = model.njoints - 1
    V = np.empty((K, nb, 6))  # spatial velocity of body i in frame i (linear, angular)
    F = np.empty((K, nb, 6))  # spatial force of parent on body i through joint i, frame i
    R = np.empty((K, nb, 3, 3))  # world rotation of frame i
    S = [np.empty((K, 6, model.joints[i].nv)) for i in range(1, model.njoints)]  # motion subspaces
    for k in range(K):
        pin.rnea(model, data, q[k], v[k], a[k])
        pin.forwardKinematics(model, data, q[k])  # data.oMi (rnea updates only the local placements)
        for i in range(1, model.njoints):
            V[k, i - 1] = data.v[i].vector
            F[k, i - 1] = data.f[i].vector
            R[k, i - 1] = data.oMi[i].rotation
            S[i - 1][k] = np.asarray(data.joints[i].S).reshape(6, -1)
    # actuator part of each joint wrench, S (Sᵀ f), and its reaction (constraint) remainder
    F_act = np.stack([np.einsum("kan,kn->ka", S[b], np.einsum("kan,ka->kn", S[b], F[:, b])) for b in range(nb)], axis=1)
    F_rea = F - F_act
    p_act = np.einsum("kba,kba->kb", F_act, V)
    p_rea = np.einsum("kba,kba->kb", F_rea, V)
    for c_idx, parent in enumerate(model.parents[1:], start=1):
        if parent == 0:
            continue
        jc = model.joints[c_idx]
        b, p = c_idx - 1, parent - 1
        # velocity of the parent link expressed in frame c: v_c − S_c q̇_c
        vp_in_c = V[:, b] - np.einsum("kan,kn->ka", S[b], v[:, jc.idx_v:jc.idx_v + jc.nv])
        p_act[:, p] -= np.einsum("ka,ka->k", F_act[:, b], vp_in_c)
        p_rea[:, p] -= np.einsum("ka,ka->k", F_rea[:, b], vp_in_c)
    # gravity power: m g · (velocity of the centre of mass), world g rotated into frame i
    g_world = np.asarray(model.gravity.linear)
    mass = np.array([model.inertias[i].mass for i in range(1, model.njoints)])
    lever = np.array([model.inertias[i].lever for i in range(1, model.njoints)])
    inertia = np.array([model.inertias[i].matrix() for i in range(1, model.njoints)])
    g_local = np.einsum("kbji,j->kbi", R, g_world)
    v_com = V[:, :, :3] + np.cross(V[:, :, 3:], lever[None])
    p_grv = mass[None] * np.einsum("kbi,kbi->kb", g_local, v_com)
    ke = 0.5 * np.einsum("kba,bac,kbc->kb", V, inertia, V)
    return p_act, p_rea, p_grv, ke


def link_powers(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Instantaneous powers (W) on each link: (actuator, reaction, gravity, kinetic energy in J)."""
    pa, pr, pg, ke = _batch_powers(model, data, np.asarray(q, float)[None], np.asarray(v, float)[None],
                                   np.asarray(a, float)[None])
    return pa[0], pr[0], pg[0], ke[0]


def link_work(model: pin.Model, t: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> LinkWork:
    """Accumulate the per-link work along sampled trajectories (trapezoidal rule per sample interval).

    Args:
        model: Pinocchio model.
        t: Sample times, s, shape (K,). Repeated times (event boundaries) are allowed.
        q, v, a: Positions, velocities, accelerations at the samples, shape (K, n).
    """
    data = model.createData()
    pa, pr, pg, KE = _batch_powers(model, data, np.asarray(q, float), np.asarray(v, float), np.asarray(a, float))
    P = np.stack([pa, pr, pg])
    K, nb = KE.shape
    dt = np.diff(t)[:, None]
    W = np.zeros((3, K, nb))
    for c in range(3):
        W[c, 1:] = np.cumsum(0.5 * (P[c, 1:] + P[c, :-1]) * dt, axis=0)
    return LinkWork(t=t, actuator=W[0], reaction=W[1], gravity=W[2], net=W[0] + W[1] + W[2], kinetic_energy=KE)
