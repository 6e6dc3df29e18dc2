"""CasADi-symbolic rigid-body dynamics built from a :class:`pinocchio.Model`.

The PyPI ``pin`` wheel ships no ``pinocchio.casadi`` module, so this module
re-implements the two recursive algorithms needed by the optimal-control
transcription with CasADi ``SX`` expressions:

* :func:`forward_dynamics` -- the articulated-body algorithm (ABA),
  ``a = M(q)^-1 (tau - h(q, v))``;
* :func:`inverse_dynamics` -- the recursive Newton-Euler algorithm (RNEA),
  ``tau = M(q) a + h(q, v)``.

Both read exactly the data ``pin.aba`` / ``pin.rnea`` read: ``model.parents``,
``model.jointPlacements``, ``model.inertias`` (mass, lever = centre of mass in
the joint frame, rotational inertia about the centre of mass),
``model.armature`` (added to the joint-space inertia diagonal, i.e. to ``D`` in
ABA and as ``armature * a`` in RNEA) and ``model.gravity``.

Conventions are Pinocchio's: spatial vectors are 6D with the linear part first
and the angular part second, every quantity of body ``i`` is expressed in the
local frame of joint ``i``, and ``liMi = jointPlacements[i] * jXq(q_i)`` maps
child-frame coordinates to parent-frame coordinates.

Units: ``q`` in rad (revolute) or m (prismatic), ``v`` in rad/s or m/s, ``a`` in
rad/s^2 or m/s^2, ``tau`` in N*m (revolute) or N (prismatic), masses in kg,
lengths in m, inertias in kg*m^2, gravity in m/s^2.

The functions are built once as ``SX`` graphs and returned as
:class:`casadi.Function` objects, which can be called on ``MX`` (and
``Function.expand``-ed or ``map``-ped) inside large NLPs. They are memoised per
process on the model's content (:meth:`pinocchio.Model.saveToString`, 0.5 ms on
the UR5 against 9 ms for an ABA graph of a thesis arm): a model changed in place
gets a new function, and equal models share one (the same object, so the
compiled kernels memoised on it are shared too). Measured on the thesis report
in one process: 59 ABA graphs built for 12 cases, 0.57 s of CPU.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
import pinocchio as pin

from .exceptions import UnsupportedJointError
from .joint_types import SUPPORTED_JOINT_TYPES

__all__ = [
    "Backend",
    "SUPPORTED_JOINT_TYPES",
    "forward_dynamics",
    "masked_forward_dynamics",
    "inverse_dynamics",
    "check_supported",
    "pinocchio_casadi_available",
]

Backend = Literal["auto", "native", "pinocchio"]

#: Functions memoised per process (:func:`_memoised`), least recently used dropped beyond this many.
MEMO_SIZE = 32
_MEMO: OrderedDict[tuple[str, str], ca.Function] = OrderedDict()
_MEMO_LOCK = threading.Lock()


def _memoised(model: pin.Model, kind: str, build: Callable[[pin.Model], ca.Function]) -> ca.Function:
    """``build(model)``, memoised on ``kind`` and the model's serialized content."""
    key = (kind, hashlib.sha256(model.saveToString().encode()).hexdigest())
    with _MEMO_LOCK:
        hit = _MEMO.get(key)
        if hit is not None:
            _MEMO.move_to_end(key)
            return hit
    fun = build(model)
    with _MEMO_LOCK:
        _MEMO[key] = fun
        while len(_MEMO) > MEMO_SIZE:
            _MEMO.popitem(last=False)
    return fun


_AXES: dict[str, int] = {"X": 0, "Y": 1, "Z": 2}


# --------------------------------------------------------------------------- #
# Model parsing
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class _Joint:
    """Static description of one supported 1-DoF joint (index ``i >= 1``)."""

    parent: int
    idx_q: int
    idx_v: int
    revolute: bool
    axis: np.ndarray  # unit axis (3,), joint frame
    aligned: int  # 0/1/2 for X/Y/Z aligned joints, -1 for unaligned ones
    R_place: np.ndarray  # (3, 3) rotation of jointPlacements[i]
    p_place: np.ndarray  # (3,) translation of jointPlacements[i], m
    S: np.ndarray  # (6,) motion subspace, linear first
    Y: np.ndarray  # (6, 6) spatial inertia of the body, joint frame
    armature: float  # kg*m^2 (revolute) or kg (prismatic)


def check_supported(model: pin.Model) -> None:
    """Raise :class:`~znw_pin.exceptions.UnsupportedJointError` unless every joint is supported.

    Args:
        model: Pinocchio model to check.

    Raises:
        UnsupportedJointError: naming the first joint (``model.names[i]``) whose
            type is not a 1-DoF revolute/prismatic joint.
    """
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = jm.shortname()
        if kind not in SUPPORTED_JOINT_TYPES or jm.nq != 1 or jm.nv != 1:
            name = str(model.names[i])
            raise UnsupportedJointError(
                f"joint {name!r} (joint id {i}) has unsupported type {kind}: only 1-DoF revolute "
                "(RX/RY/RZ/RevoluteUnaligned) and prismatic (PX/PY/PZ/PrismaticUnaligned) joints are "
                "supported; lock it with pinocchio.buildReducedModel(model, [joint_id], q_lock) to obtain "
                "a reduced model without it",
                joint_name=name, joint_type=kind, joint_id=i)


def _spatial_inertia(inertia: pin.Inertia) -> np.ndarray:
    """6x6 spatial inertia (linear first) from mass [kg], lever [m], inertia at COM [kg*m^2]."""
    m = float(inertia.mass)
    c = np.asarray(inertia.lever, dtype=float).reshape(3)
    Ic = np.asarray(inertia.inertia, dtype=float).reshape(3, 3)
    cx = _skew_np(c)
    Y = np.zeros((6, 6))
    Y[:3, :3] = m * np.eye(3)
    Y[:3, 3:] = -m * cx
    Y[3:, :3] = m * cx
    Y[3:, 3:] = Ic - m * cx @ cx
    return Y


def _skew_np(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _parse(model: pin.Model) -> list[_Joint]:
    """Extract the static tree description; index 0 of the result is joint 1."""
    check_supported(model)  # all joints 1-DoF, hence nq == nv
    armature = np.asarray(model.armature, dtype=float).reshape(-1)
    joints: list[_Joint] = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = jm.shortname()
        revolute = kind.startswith("JointModelR")
        if kind.endswith("Unaligned"):
            # The generic ``JointModel`` variant exposes no ``axis``; the concrete one does.
            concrete = jm.extract() if hasattr(jm, "extract") else jm
            axis = np.asarray(concrete.axis, dtype=float).reshape(3)
            axis = axis / np.linalg.norm(axis)
            aligned = -1
        else:
            aligned = _AXES[kind[-1]]
            axis = np.zeros(3)
            axis[aligned] = 1.0
        S = np.zeros(6)
        if revolute:
            S[3:] = axis
        else:
            S[:3] = axis
        place = model.jointPlacements[i]
        joints.append(
            _Joint(
                parent=int(model.parents[i]),
                idx_q=int(jm.idx_q),
                idx_v=int(jm.idx_v),
                revolute=revolute,
                axis=axis,
                aligned=aligned,
                R_place=np.array(place.rotation, dtype=float),
                p_place=np.array(place.translation, dtype=float).reshape(3),
                S=S,
                Y=_spatial_inertia(model.inertias[i]),
                armature=float(armature[jm.idx_v]),
            )
        )
    return joints


# --------------------------------------------------------------------------- #
# Spatial algebra on SX (6-vectors: linear first, angular second)
# --------------------------------------------------------------------------- #
def _const(a: np.ndarray) -> ca.SX:
    """Numeric array as SX, with exact zeros made structural (sparse)."""
    return ca.sparsify(ca.SX(ca.DM(a)))


def _cross3(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def _skew(p: ca.SX) -> ca.SX:
    z = ca.SX(0)
    return ca.vertcat(
        ca.horzcat(z, -p[2], p[1]),
        ca.horzcat(p[2], z, -p[0]),
        ca.horzcat(-p[1], p[0], z),
    )


def _joint_transform(j: _Joint, qi: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``liMi = jointPlacement * jXq(q)``: rotation (3x3) and translation (3, m)."""
    Rp = j.R_place
    pp = j.p_place
    if j.revolute:
        c, s = ca.cos(qi), ca.sin(qi)
        if j.aligned >= 0:
            # Elementary rotation about X/Y/Z: only two columns of Rp mix.
            k = j.aligned
            a, b = (k + 1) % 3, (k + 2) % 3
            ca_col = _const(Rp[:, a])
            cb_col = _const(Rp[:, b])
            cols = [None, None, None]
            cols[k] = _const(Rp[:, k])
            cols[a] = ca_col * c + cb_col * s
            cols[b] = cb_col * c - ca_col * s
            R = ca.horzcat(*cols)
        else:
            u = j.axis
            # Rodrigues: R = c I + s [u]x + (1 - c) u u^T
            Rj = c * ca.SX.eye(3) + s * _const(_skew_np(u)) + (1 - c) * _const(np.outer(u, u))
            R = ca.mtimes(_const(Rp), Rj)
        p = _const(pp)
    else:
        R = _const(Rp)
        p = _const(pp) + _const(Rp @ j.axis) * qi
    return R, p


def _act_inv(R: ca.SX, p: ca.SX, m: ca.SX) -> ca.SX:
    """Motion expressed in the parent frame -> child frame (``liMi.actInv``)."""
    lin, ang = m[:3], m[3:]
    Rt = R.T
    return ca.vertcat(ca.mtimes(Rt, lin - _cross3(p, ang)), ca.mtimes(Rt, ang))


def _act_force(R: ca.SX, p: ca.SX, f: ca.SX) -> ca.SX:
    """Force expressed in the child frame -> parent frame (``liMi.act``)."""
    fl = ca.mtimes(R, f[:3])
    return ca.vertcat(fl, ca.mtimes(R, f[3:]) + _cross3(p, fl))


def _act_inv_matrix(R: ca.SX, p: ca.SX) -> ca.SX:
    """6x6 matrix ``X`` of ``liMi.actInv`` on motions; ``X.T`` maps child forces to parent."""
    Rt = R.T
    return ca.blockcat([[Rt, -ca.mtimes(Rt, _skew(p))], [ca.SX(3, 3), Rt]])


def _cross_motion(v: ca.SX, m: ca.SX) -> ca.SX:
    """Spatial motion cross product ``v x m``."""
    vl, va = v[:3], v[3:]
    ml, ma = m[:3], m[3:]
    return ca.vertcat(_cross3(va, ml) + _cross3(vl, ma), _cross3(va, ma))


def _cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """Spatial force cross product ``v x* f``."""
    vl, va = v[:3], v[3:]
    fl, fa = f[:3], f[3:]
    return ca.vertcat(_cross3(va, fl), _cross3(va, fa) + _cross3(vl, fl))


def _gravity_bias(model: pin.Model) -> ca.SX:
    """Root acceleration ``a_0 = -gravity`` (6D, m/s^2 and rad/s^2)."""
    g = model.gravity
    return -_const(np.concatenate([np.asarray(g.linear, float), np.asarray(g.angular, float)]))


# --------------------------------------------------------------------------- #
# Native algorithms
# --------------------------------------------------------------------------- #
def _native_aba(model: pin.Model) -> ca.Function:
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    tau = ca.SX.sym("tau", model.nv)
    a = _aba_expression(model, q, v, tau)
    return ca.Function("aba", [q, v, tau], [a], ["q", "v", "tau"], ["a"])


def masked_forward_dynamics(model: pin.Model) -> ca.Function:
    """``a = aba_w(q, v, tau, w)``: ABA in which every joint with ``w_i = 0`` is locked (q̈_i = 0, its
    torque input ignored) and every joint with ``w_i = 1`` is driven by ``tau_i``.

    The lock enters the articulated-body recursion as ``D_i^-1 -> w_i / D_i``, so a locked joint
    passes its whole articulated inertia to its parent: the dynamics of the arm with that joint
    rigid, without forming or factorising the mass matrix. The torque that holds a locked joint is
    ``inverse_dynamics(q, v, a)`` at the returned ``a``. Native backend only (supported 1-DoF joints).
    """
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    tau = ca.SX.sym("tau", model.nv)
    w = ca.SX.sym("w", model.nv)
    a = _aba_expression(model, q, v, tau, w)
    return ca.Function("aba_w", [q, v, tau, w], [a], ["q", "v", "tau", "w"], ["a"])


@dataclass(frozen=True)
class _Kinematics:
    """The forward velocity pass shared by ABA and RNEA, one entry a joint: the joint transforms
    ``(Rs, ps)``, motion subspaces ``Ss``, spatial velocities ``vel`` and velocity-product
    accelerations ``cs`` (``v_i x v_J``)."""

    Rs: list[ca.SX]
    ps: list[ca.SX]
    Ss: list[ca.SX]
    vel: list[ca.SX]
    cs: list[ca.SX]


def _kinematics(joints: list[_Joint], q: ca.SX, v: ca.SX) -> _Kinematics:
    kin = _Kinematics([], [], [_const(j.S) for j in joints], [], [])
    for k, j in enumerate(joints):
        R, p = _joint_transform(j, q[j.idx_q])
        vJ = kin.Ss[k] * v[j.idx_v]
        if j.parent > 0:
            vi = _act_inv(R, p, kin.vel[j.parent - 1]) + vJ
            ci = _cross_motion(vi, vJ)
        else:
            vi = vJ
            ci = ca.SX.zeros(6, 1)  # v_i x v_J = 0 when v_i = v_J
        kin.Rs.append(R)
        kin.ps.append(p)
        kin.vel.append(vi)
        kin.cs.append(ci)
    return kin


def _aba_expression(model: pin.Model, q: ca.SX, v: ca.SX, tau: ca.SX, w: ca.SX | None = None) -> ca.SX:
    """The ABA accelerations as an SX expression of (q, v, tau); ``w`` (0/1 per joint) locks joints."""
    joints = _parse(model)
    n = len(joints)

    # Pass 1: kinematics and bias forces.
    kin = _kinematics(joints, q, v)
    Rs, ps, Ss, cs = kin.Rs, kin.ps, kin.Ss, kin.cs
    IA: list[ca.SX] = [_const(j.Y) for j in joints]
    pA: list[ca.SX] = [_cross_force(vi, ca.mtimes(Y, vi)) for vi, Y in zip(kin.vel, IA, strict=True)]

    # Pass 2: articulated inertias, backward.
    Us: list[ca.SX] = [ca.SX()] * n
    Dinv: list[ca.SX] = [ca.SX()] * n
    us: list[ca.SX] = [ca.SX()] * n
    for k in range(n - 1, -1, -1):
        j = joints[k]
        S = Ss[k]
        U = ca.mtimes(IA[k], S)
        D = ca.dot(S, U) + j.armature
        di = 1.0 / D if w is None else w[j.idx_v] / D
        ui = tau[j.idx_v] - ca.dot(S, pA[k])
        Us[k], Dinv[k], us[k] = U, di, ui
        if j.parent > 0:
            Ia = IA[k] - ca.mtimes(U * di, U.T)
            pa = pA[k] + ca.mtimes(Ia, cs[k]) + U * (di * ui)
            X = _act_inv_matrix(Rs[k], ps[k])
            lam = j.parent - 1
            IA[lam] = IA[lam] + ca.mtimes(X.T, ca.mtimes(Ia, X))
            pA[lam] = pA[lam] + _act_force(Rs[k], ps[k], pa)

    # Pass 3: accelerations, forward.
    a0 = _gravity_bias(model)
    acc: list[ca.SX] = []
    qdd = [ca.SX(0)] * model.nv
    for k, j in enumerate(joints):
        parent_acc = acc[j.parent - 1] if j.parent > 0 else a0
        ai = _act_inv(Rs[k], ps[k], parent_acc) + cs[k]
        qk = Dinv[k] * (us[k] - ca.dot(Us[k], ai))
        qdd[j.idx_v] = qk
        acc.append(ai + Ss[k] * qk)

    return ca.vertcat(*qdd) if qdd else ca.SX(0, 1)


def _native_rnea(model: pin.Model) -> ca.Function:
    joints = _parse(model)
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    a = ca.SX.sym("a", model.nv)

    a0 = _gravity_bias(model)
    kin = _kinematics(joints, q, v)
    Rs, ps, Ss = kin.Rs, kin.ps, kin.Ss
    acc: list[ca.SX] = []
    forces: list[ca.SX] = []

    for k, j in enumerate(joints):
        R, p, vi = Rs[k], ps[k], kin.vel[k]
        aJ = Ss[k] * a[j.idx_v]
        if j.parent > 0:
            ai = _act_inv(R, p, acc[j.parent - 1]) + aJ + kin.cs[k]
        else:
            ai = _act_inv(R, p, a0) + aJ
        Y = _const(j.Y)
        acc.append(ai)
        forces.append(ca.mtimes(Y, ai) + _cross_force(vi, ca.mtimes(Y, vi)))

    tau = [ca.SX(0)] * model.nv
    for k in range(len(joints) - 1, -1, -1):
        j = joints[k]
        tau[j.idx_v] = ca.dot(Ss[k], forces[k]) + j.armature * a[j.idx_v]
        if j.parent > 0:
            lam = j.parent - 1
            forces[lam] = forces[lam] + _act_force(Rs[k], ps[k], forces[k])

    out = ca.vertcat(*tau) if tau else ca.SX(0, 1)
    return ca.Function("rnea", [q, v, a], [out], ["q", "v", "a"], ["tau"])


# --------------------------------------------------------------------------- #
# pinocchio.casadi backend (only when the bindings are available)
# --------------------------------------------------------------------------- #
def pinocchio_casadi_available() -> bool:
    """Whether ``pinocchio.casadi`` can be imported (it is absent from the PyPI wheel)."""
    try:
        import pinocchio.casadi  # noqa: F401
    except ImportError:
        return False
    return True


def _cpin_function(model: pin.Model, algo: str) -> ca.Function:
    import pinocchio.casadi as cpin

    cmodel = cpin.Model(model)
    cdata = cmodel.createData()
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    if algo == "aba":
        tau = ca.SX.sym("tau", model.nv)
        a = cpin.aba(cmodel, cdata, q, v, tau)
        return ca.Function("aba", [q, v, tau], [a], ["q", "v", "tau"], ["a"])
    acc = ca.SX.sym("a", model.nv)
    tau = cpin.rnea(cmodel, cdata, q, v, acc)
    return ca.Function("rnea", [q, v, acc], [tau], ["q", "v", "a"], ["tau"])


def _use_pinocchio(backend: str) -> bool:
    if backend == "native":
        return False
    if backend == "pinocchio":
        if not pinocchio_casadi_available():
            raise ImportError(
                "backend='pinocchio' requires pinocchio.casadi, which the installed "
                "pinocchio (e.g. the PyPI 'pin' wheel) does not provide; use backend='native'"
            )
        return True
    if backend == "auto":
        return pinocchio_casadi_available()
    raise ValueError(f"backend must be 'auto', 'native' or 'pinocchio', got {backend!r}")


# --------------------------------------------------------------------------- #
# Public API
# --------------------------------------------------------------------------- #
def forward_dynamics(model: pin.Model, *, backend: Backend = "auto") -> ca.Function:
    """Symbolic forward dynamics (ABA) of ``model`` as a CasADi Function.

    Args:
        model: Pinocchio model whose joints are all 1-DoF revolute or prismatic
            (native backend). Armature and gravity are read from the model.
        backend: ``"native"`` always uses this module's SX implementation;
            ``"pinocchio"`` uses ``pinocchio.casadi`` (``cpin.aba``) and fails
            with :class:`ImportError` when it is missing; ``"auto"`` uses
            ``pinocchio.casadi`` when importable, else the native one.

    Returns:
        ``casadi.Function`` named ``"aba"``: ``(q[nq] rad|m, v[nv] rad/s|m/s,
        tau[nv] N*m|N) -> a[nv] rad/s^2|m/s^2``.

    Raises:
        UnsupportedJointError: (native backend) a joint is not a supported
            1-DoF revolute/prismatic joint; the message names it.
        ValueError: unknown ``backend``.
    """
    if _use_pinocchio(backend):
        return _memoised(model, "cpin_aba", lambda m: _cpin_function(m, "aba"))
    return _memoised(model, "aba", _native_aba)


def inverse_dynamics(model: pin.Model, *, backend: Backend = "auto") -> ca.Function:
    """Symbolic inverse dynamics (RNEA) of ``model`` as a CasADi Function.

    Args:
        model: Pinocchio model whose joints are all 1-DoF revolute or prismatic
            (native backend). Armature (as ``armature * a``) and gravity are
            included, as in ``pin.rnea``.
        backend: see :func:`forward_dynamics`.

    Returns:
        ``casadi.Function`` named ``"rnea"``: ``(q[nq] rad|m, v[nv] rad/s|m/s,
        a[nv] rad/s^2|m/s^2) -> tau[nv] N*m|N``.

    Raises:
        UnsupportedJointError: (native backend) a joint is not a supported
            1-DoF revolute/prismatic joint; the message names it.
        ValueError: unknown ``backend``.
    """
    if _use_pinocchio(backend):
        return _memoised(model, "cpin_rnea", lambda m: _cpin_function(m, "rnea"))
    return _memoised(model, "rnea", _native_rnea)
