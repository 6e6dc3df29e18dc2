"""ZNW, the near-minimum-time planner (ocp.near_min_time), EMTC and TOPP-RA on the same moves and limits.

TOPP-RA (``toppra``, extra ``.[peers]``) time-parametrizes the straight joint-space path under the
joint torque bounds (inverse dynamics from ``pin.rnea``) and, unless ``--torque-only``, the URDF
velocity limits; ZNW and EMTC pick their own paths under the same bounds. Printed side by side:
motion time t_f, solve time, status and the regime (torque- or velocity-limited).

    python benchmarks/peers.py                          # UR5-6 reference move, both regimes, no EMTC
    python benchmarks/peers.py --emtc                   # + EMTC (minutes on UR5-6)
    python benchmarks/peers.py --arm ur5 --joints shoulder_pan_joint shoulder_lift_joint elbow_joint \\
        --q0 0.8 -0.6 0.7 --emtc --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from znw_pin import load_arm

from znw_app.sweep.methods import MethodOptions, get_method
from znw_app.sweep.toppra_path import solve_toppra

__all__ = ["compare"]


def _row(method: str, d: dict[str, Any], wall: float, regime: str) -> dict[str, Any]:
    return {"method": method, "status": d["status"], "tf": d["tf"], "solve_time_s": d["solve_time_s"], "wall_s": wall,
            "peak_torque_ratio": d.get("peak_torque_ratio"), "regime": regime}


def compare(arm: Any, q0: list[float], qf: list[float], velocity_limits: bool, emtc: bool,
            multi: bool = True) -> list[dict[str, Any]]:
    """One row per method for this move and regime."""
    rows = []
    opt = MethodOptions(velocity_limits=velocity_limits)
    t = time.perf_counter()
    z = get_method("znw")(arm, q0, qf, opt)
    cruise = any(j.get("cruise") for j in z["joints"])
    rows.append(_row("znw", z, time.perf_counter() - t, ("velocity" if cruise else "torque") if z["found"] else ""))
    if multi:
        t = time.perf_counter()
        m = get_method("multi")(arm, q0, qf, opt)
        rows.append(_row("multi", m, time.perf_counter() - t, ""))
    if emtc:
        t = time.perf_counter()
        e = get_method("emtc")(arm, q0, qf, opt)
        pv = (e.get("emtc") or {}).get("peak_velocity_ratio") or 0.0
        rows.append(_row("emtc", e, time.perf_counter() - t, "velocity" if velocity_limits and pv >= 0.995 else "torque"))
    for _ in range(2):  # the second call is the warm timing (first imports/initializes toppra)
        t = time.perf_counter()
        p = solve_toppra(arm, q0, qf, velocity_limits=velocity_limits)
        wall = time.perf_counter() - t
    rows.append(_row("toppra (straight path)", p, wall, p["toppra"]["regime"]))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", default="ur5")
    ap.add_argument("--joints", nargs="+")
    ap.add_argument("--q0", nargs="+", type=float, default=[0.8, -0.6, 0.7, 0.5, 0.6, 0.9])
    ap.add_argument("--qf", nargs="+", type=float)
    ap.add_argument("--emtc", action="store_true", help="also EMTC (slow on many joints)")
    ap.add_argument("--no-multi", action="store_false", dest="multi", help="skip the near-minimum-time planner")
    ap.add_argument("--torque-only", action="store_true", help="only the torque-bounds-only regime")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    arm = load_arm(a.arm, joints=a.joints)
    q0 = a.q0[:arm.n]
    qf = a.qf or [0.0] * arm.n
    out = []
    regimes = (False,) if a.torque_only else (False, True)
    for vel in regimes:
        for r in compare(arm, q0, qf, vel, a.emtc, a.multi):
            out.append(dict(r, limits="torque + URDF velocity" if vel else "torque only"))
    if a.json:
        print(json.dumps({"arm": arm.name, "joints": list(arm.joint_names), "q0": q0, "qf": qf, "rows": out}, indent=1))
        return 0
    print(f"{arm.name} ({arm.n} joints) q0 = {q0} -> qf = {qf}")
    print(f"{'limits':<24} {'method':<24} {'status':<26} {'t_f [s]':>9} {'solve [s]':>10} {'peak tau':>9}  regime")
    for r in out:
        tf = "—" if r["tf"] is None else f"{r['tf']:.4f}"
        pk = "—" if r["peak_torque_ratio"] is None else f"{r['peak_torque_ratio']:.4f}"
        print(f"{r['limits']:<24} {r['method']:<24} {r['status']:<26} {tf:>9} {r['solve_time_s']:>10.4f} {pk:>9}  "
              f"{r['regime']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
