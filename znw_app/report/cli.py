"""``znw report``: the thesis comparison report (see :mod:`znw_app.report.build`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .build import build_report

__all__ = ["add_report_command", "DEFAULT_OUT"]

#: Default output folder, relative to the current directory.
DEFAULT_OUT = "znw-report"


def add_report_command(sub: Any) -> None:
    """Add ``report`` to the ``znw`` subparsers ``sub``."""
    p = sub.add_parser("report", help="the thesis comparison report: index.md, index.html, results.json, figures")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder (default ./{DEFAULT_OUT}/; the repository's copy is reports/thesis)")
    p.add_argument("--fast", action="store_true", help="CI mode: no mesh-independence study (same numbers otherwise)")
    p.add_argument("--cases", nargs="+", metavar="ID", help="case ids to include (default: all; see urdf/cases.toml)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(handler=_run_report)


def _run_report(args: argparse.Namespace) -> int:
    def progress(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    results = build_report(Path(args.out), args.cases, fast=args.fast, progress=progress)
    failed = [c["id"] for c in results["cases"] if not c["verification"]["passed"]]
    print(f"{Path(args.out) / 'index.html'}")
    if failed:
        print(f"znw report: verification failed for {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
