"""The report layer: the thesis comparison (``znw report``) built on :mod:`znw_pin` and :mod:`ocp`."""

from __future__ import annotations

from .build import build_report, select_cases
from .closed_loop import ClosedLoopOptions
from .study import CaseStudy, StudyOptions, study_case

__all__ = ["build_report", "select_cases", "ClosedLoopOptions", "CaseStudy", "StudyOptions", "study_case"]
