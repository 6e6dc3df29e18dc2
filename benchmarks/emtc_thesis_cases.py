"""EMTC of every thesis case (or of the case ids given as arguments), one line per case.

Columns: id | printed EMTC t_f | our t_f | patterns | solve time s | re-simulation error |
ours faster than printed | status | ZNW t_f | switching times. A case without a printed EMTC
t_f shows ``-`` in the printed and "faster" columns.

Usage: ``python benchmarks/emtc_thesis_cases.py [case_id ...]``
"""

from __future__ import annotations

import sys

from ocp.emtc import solve_emtc
from znw_pin import load_arm
from znw_pin.cases import load_cases


def main(ids: list[str]) -> None:
    for c in load_cases():
        if ids and c.id not in ids:
            continue
        arm = load_arm(c.arm, gravity=c.gravity)
        r = solve_emtc(arm, c.q0, c.qf)
        te = r.terminal_error
        tes = f"{max(te.position, te.velocity):.1e}" if te else "-"
        printed = c.emtc.get("tf")
        faster = "-" if printed is None else str(r.tf < printed)
        switches = [[round(x, 4) for x in s] for s in r.switch_times]
        print(f"{c.id}|{printed if printed is not None else '-'}|{r.tf:.6f}|{','.join(r.patterns)}|"
              f"{r.solve_time_s:.2f}|{tes}|{faster}|{r.status}|znw={r.znw_tf:.6f}|sw={switches}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
