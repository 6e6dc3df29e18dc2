"""``znw simulate``: closed-loop Monte Carlo of the online ZNW controllers and their baselines.

Prints one table row per controller (or ``--json``: ``{"controllers": [...], "settings": {...}}``),
a progress bar on stderr, and with ``--plot`` the q, q̇ and τ of run 0 of every controller against
the nominal ZNW motion, the PD takeover marked.
"""

from __future__ import annotations

import argparse
import json
import sys

from znw_pin.closed_loop import CONTROLLER_NAMES, LoopSettings, library_controllers, parse_disturbance, run_monte_carlo

from .arguments import add_arm_arguments, arm_from_args, parse_number, parse_numbers
from .backend import use_headless_backend
from .exceptions import ArgumentError

__all__ = ["add_simulate_command"]


def add_simulate_command(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` to the ``znw`` sub-commands."""
    p = sub.add_parser("simulate", help="closed-loop simulation / Monte Carlo of the online ZNW controllers")
    add_arm_arguments(p)
    p.add_argument("--controller", nargs="+", choices=CONTROLLER_NAMES, metavar="NAME",
                   help=f"controllers ({', '.join(CONTROLLER_NAMES)}); default all")
    p.add_argument("--mismatch", default="0", metavar="F", help="link mass/COM/inertia scale range, 0.2 = ±20 %% (default 0)")
    p.add_argument("--noise", nargs="+", metavar="S", help="position noise σ rad [velocity noise σ rad/s, default the same]")
    p.add_argument("--delay", default="0", metavar="K", help="measurement delay, samples (default 0)")
    p.add_argument("--disturbance", metavar="SPEC", help="step:T:A, impulse:T:A[:W] or random:A[:TC] (A: fraction of the bound)")
    p.add_argument("--rate-limit", nargs="+", dest="rate_limit", metavar="R", help="actuator slew-rate bound, N·m/s (one or per joint)")
    p.add_argument("--lag", metavar="T", help="actuator first-order lag, s")
    p.add_argument("--rate", default="1000", metavar="HZ", help="sample rate, Hz (default 1000)")
    p.add_argument("--replan-rate", default="100", dest="replan_rate", metavar="HZ", help="re-plan rate, Hz (default 100)")
    p.add_argument("--t-end", dest="t_end", metavar="T", help="horizon, s (default 5 t_f + 1)")
    p.add_argument("--runs", default="1", metavar="N", help="Monte Carlo runs (default 1)")
    p.add_argument("--seed", default="0", metavar="S", help="seed (default 0)")
    p.add_argument("--workers", default="1", metavar="N", help="processes the runs are spread over (default 1)")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of the table")
    p.add_argument("--plot", metavar="FILE.png", help="figure of run 0: q, q̇, τ per controller vs the nominal motion")
    p.set_defaults(handler=_run_simulate)


def _int(text: str, option: str, minimum: int) -> int:
    x = parse_number(text, option)
    if x != int(x) or x < minimum:
        raise ArgumentError(f"{option}: expected a whole number >= {minimum}, got {text!r}")
    return int(x)


def _positive(text: str, option: str) -> float:
    x = parse_number(text, option)
    if x <= 0:
        raise ArgumentError(f"{option}: expected a number > 0, got {text!r}")
    return x


def _run_simulate(args: argparse.Namespace) -> int:
    mismatch = parse_number(args.mismatch, "--mismatch")
    if not 0 <= mismatch <= 0.9:
        raise ArgumentError(f"--mismatch: expected a fraction in [0, 0.9] (0.2 = ±20 %), got {args.mismatch!r}")
    noise = parse_numbers(args.noise, "--noise") or [0.0]
    if len(noise) > 2 or min(noise) < 0:
        raise ArgumentError(f"--noise: expected 1 or 2 standard deviations >= 0 (rad, rad/s), got {args.noise}")
    runs = _int(args.runs, "--runs", 1)
    seed = _int(args.seed, "--seed", 0)
    delay = _int(args.delay, "--delay", 0)
    workers = _int(args.workers, "--workers", 1)
    rate = _positive(args.rate, "--rate")
    replan_rate = _positive(args.replan_rate, "--replan-rate")
    rl = parse_numbers(args.rate_limit, "--rate-limit")
    if rl is not None and min(rl) <= 0:
        raise ArgumentError(f"--rate-limit: expected slew-rate bounds > 0 N·m/s, got {args.rate_limit}")
    lag = _positive(args.lag, "--lag") if args.lag is not None else None
    disturbance = parse_disturbance(args.disturbance)
    arm = arm_from_args(args)
    if rl is not None and len(rl) not in (1, arm.n):
        raise ArgumentError(f"--rate-limit: expected 1 or {arm.n} values, got {len(rl)}")
    q0 = parse_numbers(args.q0, "--q0")
    qf = parse_numbers(args.qf, "--qf")
    names = args.controller or list(CONTROLLER_NAMES)
    lib = library_controllers(replan_period=1.0 / replan_rate)
    specs = []
    for name in dict.fromkeys(names):
        if name == "open-loop-emtc":
            from ocp.playback import emtc_playback_spec  # noqa: PLC0415 - EMTC (CasADi) only when asked

            specs.append(emtc_playback_spec(arm, q0, qf))
        else:
            specs.append(lib[name])
    from znw_pin import solve_znw  # noqa: PLC0415

    plan = solve_znw(arm, q0, qf, velocity_limits=False)
    if not plan.found:
        raise ArgumentError(f"--q0/--qf: the offline ZNW plan is not solved ({plan.status}: {plan.message})")
    t_end = _positive(args.t_end, "--t-end") if args.t_end is not None else 5.0 * plan.tf + 1.0
    settings = LoopSettings(rate=rate, t_end=t_end, position_noise=noise[0], velocity_noise=noise[-1], delay=delay,
                            rate_limit=None if rl is None else (rl[0] if len(rl) == 1 else tuple(rl)), lag=lag)
    from tqdm import tqdm  # noqa: PLC0415

    with tqdm(total=runs * len(specs), desc="znw simulate", unit="run", file=sys.stderr, leave=False) as bar:
        result = run_monte_carlo(arm, q0, qf, specs, settings=settings, runs=runs, seed=seed, mismatch=mismatch,
                                 disturbance=disturbance, reference=mismatch > 0, keep_runs=bool(args.plot), plan=plan,
                                 progress=bar.update, workers=workers)
    if args.plot:
        use_headless_backend()
        from znw_pin.closed_loop.figures import plot_runs  # noqa: PLC0415 - matplotlib only when drawing

        plot_runs(arm, plan, {k: v[0] for k, v in result.runs.items() if v}, path=args.plot)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        s = result.settings
        print(f"closed loop on {arm.name}: {runs} run(s), mismatch ±{100 * mismatch:g} %, noise {noise[0]:g} rad / "
              f"{noise[-1]:g} rad/s, delay {delay} samples, {rate:g} Hz, disturbance {s['disturbance']}, "
              f"rate limit {rl if rl else 'none'}; nominal ZNW t_f = {plan.tf:.6f} s")
        print(result.table())
        print(f"  criterion: {s['criterion']['text']}")
        print(f"  thesis switch rule: {s['thesis_switch_rule']}")
        print(f"  replan: {s['replan_rule']}")
        print(f"  PD/PID gains: {s['gains']['source']}")
        if args.plot:
            print(f"  figure: {args.plot}")
    return 0
