#!/usr/bin/env bash
# Regenerate reports/ur5/ from the repository root: four sweeps (each resumes after an interruption and
# is skipped when complete), then the report. Usage:
#   reports/ur5/regenerate.sh                          # as committed
#   reports/ur5/regenerate.sh --restart-velocity       # discard and re-run the two velocity-limited sweeps
# WORKERS=K sets the worker processes (default 2).
set -euo pipefail
cd "$(dirname "$0")/../.."
W="${WORKERS:-2}"
S=reports/ur5/sweeps
UR5_3=(--joints shoulder_pan_joint shoulder_lift_joint elbow_joint)
# with the URDF velocity limits EMTC takes solve_emtc's default path (--emtc-fast: the velocity-limited path,
# TOPP-RA seed + direct 40 -> 80 intervals + boundary-arc refinement); the 4-start multi-start has no boundary
# arcs and took > 28 min a move here (since 2026-12-24 the default, --emtc-starts auto, does the same where
# a move's velocity limits bind; the flags below are the ones these sweeps were made with)
VEL_METHODS=znw,toppra,emtc,multi
VEL_FLAGS=(--emtc-fast)
if [[ "${1:-}" == "--restart-velocity" ]]; then
  VEL_FLAGS+=(--restart)
fi
set -x
znw sweep ur5 "${UR5_3[@]}" --moves reports/ur5/moves.csv --methods znw,emtc,toppra,multi --no-velocity-limits \
  --emtc-starts 4 --workers "$W" --out "$S/ur5_3_torque"
znw sweep ur5 "${UR5_3[@]}" --moves reports/ur5/moves.csv --methods "$VEL_METHODS" "${VEL_FLAGS[@]}" \
  --workers "$W" --out "$S/ur5_3_velocity"
# UR5-6 torque only: EMTC by its fast path (--emtc-fast); the default 4-start multi-start had not finished the
# reference move after 20 min here (see sweeps/ur5_6_torque/note.md)
znw sweep ur5 --moves reports/ur5/moves_ur5_6.csv --methods znw,emtc,toppra,multi --no-velocity-limits --emtc-fast \
  --workers "$W" --out "$S/ur5_6_torque"
znw sweep ur5 --moves reports/ur5/moves_ur5_6.csv --methods "$VEL_METHODS" "${VEL_FLAGS[@]}" \
  --workers "$W" --out "$S/ur5_6_velocity"
znw report --sweep "$S" --out reports/ur5 --no-embed --detail reference large random_1
