"""Autograder of the classroom assignments.

Usage (from the repository root)::

    python -m amr_gym.classroom.grade assignments/beat_lead/student.py
    python -m amr_gym.classroom.grade assignments/reidentify_noise/student.py
    python -m amr_gym.classroom.grade my_file.py --assignment beat_lead

The assignment is the name of the folder the student file sits in, unless
``--assignment`` says otherwise. The grader prints a table and one line
``VERDICT: PASS`` or ``VERDICT: FAIL`` with the reason; the exit code is 0 for a pass, 1
for a fail, 2 when the student's code could not be loaded or raised.

Assignments:

- ``beat_lead``: ``make_controller()`` returns a controller (``reset()``, ``act(obs)``).
  It is scored with the project's standard evaluation, :mod:`amr_gym.bench.protocol`'s
  held-out tracks, seeds and noise, through :func:`amr_gym.bench.evaluation.evaluate`, next to
  the paper's lead compensator. PASS: it completes at least as many episodes as the lead
  and its mean RMS tracking error is lower.
- ``reidentify_noise``: ``identify(data)`` receives an
  :class:`amr_gym.workflow.identification.ExperimentData` of the paper's P-loop experiment with
  ``NOISE_PX`` of camera noise and returns ``G_ol(s)`` (a python-control transfer function
  or ``(num, den)``). Scored on a fresh validation experiment (a seed the student does
  not see): the closed loop ``K ZOH(G_ol)`` must predict the measured centroid within
  ``FIT_SLACK`` points of the NRMSE fit the reference pipeline
  (:func:`amr_gym.workflow.identification.identify`) reaches on the same data; on the
  ``identified`` plant, whose true model is the paper's ``G_ol(s)``, the frequency
  response must also be within ``MAX_MAG_DB`` / ``MAX_PHASE_DEG`` of the truth between 1
  and 8 rad/s (the crossover band).
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from amr_gym.bench.protocol import CONDITIONS

#: Camera noise of the re-identification assignment, pixels: the protocol's (1 px).
NOISE_PX = CONDITIONS["measurement_noise_px"]
#: Seeds of the re-identification experiments: training data, hidden validation data.
TRAIN_SEED, VALIDATION_SEED = 7, 1007
#: Allowed shortfall of the student's validation fit behind the reference pipeline's.
FIT_SLACK = 5.0
#: Largest frequency-response errors on the identified plant (1-8 rad/s).
MAX_MAG_DB, MAX_PHASE_DEG = 1.0, 5.0

ASSIGNMENTS = ("beat_lead", "reidentify_noise")
#: Plant of the re-identification assignment: the identified one, whose true model is the
#: paper's G_ol and has the paper's structure (the kinematic plant's loop adds 100 ms of
#: webcam latency and a motor pole; ``grade(..., plant="kinematic")`` grades on it).
REIDENTIFY_PLANT = "identified"


@dataclass
class Verdict:
    """What the grader decided, and why."""

    assignment: str
    passed: bool
    reason: str
    scores: dict = field(default_factory=dict)
    error: bool = False

    @property
    def exit_code(self) -> int:
        """0 pass, 1 fail, 2 error in the student's code."""
        return 2 if self.error else (0 if self.passed else 1)

    def line(self) -> str:
        """The verdict line."""
        word = "ERROR" if self.error else ("PASS" if self.passed else "FAIL")
        return f"VERDICT: {word} ({self.assignment}): {self.reason}"


def load_student(path: str | Path) -> ModuleType:
    """Import the student's file as a module."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no student file at {path}")
    spec = importlib.util.spec_from_file_location(f"student_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # so that a student's dataclasses work
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[spec.name]
        raise
    return module


def _student_error(assignment: str, what: str, exc: BaseException) -> Verdict:
    tb = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return Verdict(assignment, False, f"{what} raised {tb}", error=True)


# --------------------------------------------------------------------------- beat_lead


def grade_beat_lead(module: ModuleType, *, protocol=None) -> Verdict:
    """Score ``module.make_controller()`` against the lead on the standard protocol."""
    from amr_gym.baselines.classical import LeadCompensator
    from amr_gym.bench import protocol as proto
    from amr_gym.bench import scoring
    from amr_gym.bench.evaluation import PolicyError, evaluate

    name = "beat_lead"
    protocol = protocol or proto.default_protocol()
    if not hasattr(module, "make_controller"):
        return Verdict(name, False, "the file defines no make_controller()", error=True)
    try:
        controller = module.make_controller()
    except Exception as exc:  # student code may raise anything
        return _student_error(name, "make_controller()", exc)
    kwargs = {"tracks": protocol.tracks, "seeds": protocol.seeds, "env_kwargs": protocol.env_kwargs}
    try:
        student = scoring.aggregate(evaluate(controller, name="student", **kwargs))
    except PolicyError as exc:
        return _student_error(name, "the controller", exc)
    lead = scoring.aggregate(evaluate(LeadCompensator(), name="lead", **kwargs))
    scores = {
        "student": student,
        "lead": lead,
        "episodes": len(protocol.episodes),
        "plant": protocol.plant,
    }
    if student["completed"] < lead["completed"]:
        return Verdict(
            name,
            False,
            f"completes {student['completed']:.0%} of the episodes, "
            f"the lead {lead['completed']:.0%}",
            scores,
        )
    if not student["rms_error_px"] < lead["rms_error_px"]:
        return Verdict(
            name,
            False,
            f"RMS error {student['rms_error_px']:.2f} px is not "
            f"below the lead's {lead['rms_error_px']:.2f} px",
            scores,
        )
    return Verdict(
        name,
        True,
        f"RMS error {student['rms_error_px']:.2f} px < lead's "
        f"{lead['rms_error_px']:.2f} px, completing {student['completed']:.0%} "
        f"(lead {lead['completed']:.0%}) of {len(protocol.episodes)} held-out "
        "episodes",
        scores,
    )


# --------------------------------------------------------------------------- reidentify


def _as_tf(model):
    import control as ct

    if isinstance(model, ct.TransferFunction):
        g = model
    else:
        num, den = model
        g = ct.tf(list(np.atleast_1d(num)), list(np.atleast_1d(den)))
    if not g.isctime(strict=True):
        raise TypeError("identify() must return a continuous-time G_ol(s) (dt = 0)")
    return g


def _validation_fit(g, valid) -> float:
    """NRMSE fit of the P loop closed around ``g`` on the validation run (-inf if that
    loop is unstable).
    """
    import control as ct

    from amr_gym import paper
    from amr_gym.workflow import identification as idn

    loop = ct.feedback(valid.gain * ct.c2d(g, paper.TS, "zoh"), 1)
    if np.any(np.abs(loop.poles()) >= 1.0):
        return -np.inf
    return idn.fit_percent(valid.y, idn.simulate(loop, valid.r))


@functools.lru_cache(maxsize=4)
def _reidentify_reference(plant: str):
    """Training and validation runs, and the reference pipeline's validation fit (the
    same for every student, so computed once per plant).
    """
    from amr_gym.workflow import identification as idn

    train = idn.run_experiment(
        plant=plant, track="straight", seed=TRAIN_SEED, measurement_noise_px=NOISE_PX
    )
    valid = idn.run_experiment(
        plant=plant, track="straight", seed=VALIDATION_SEED, measurement_noise_px=NOISE_PX
    )
    return train, valid, _validation_fit(idn.identify(train).g_ol, valid)


def grade_reidentify_noise(module: ModuleType, *, plant: str | None = None) -> Verdict:
    """Score ``module.identify(data)`` on hidden validation data (see the module doc)."""
    from amr_gym.workflow import identification as idn

    name = "reidentify_noise"
    plant = plant or REIDENTIFY_PLANT
    if not hasattr(module, "identify"):
        return Verdict(name, False, "the file defines no identify(data)", error=True)
    train, valid, fit_ref = _reidentify_reference(plant)
    try:
        g_student = _as_tf(module.identify(train))
    except Exception as exc:  # student code may raise anything
        return _student_error(name, "identify(data)", exc)
    fit = _validation_fit(g_student, valid)
    scores = {
        "plant": plant,
        "fit_percent": fit,
        "reference_fit_percent": fit_ref,
        "student_poles": np.sort_complex(g_student.poles()).tolist(),
    }
    if not fit >= fit_ref - FIT_SLACK:
        why = (
            "the P loop closed around your model is unstable"
            if fit == -np.inf
            else f"validation fit {fit:.1f} % is more than {FIT_SLACK:g} points below "
            f"the reference pipeline's {fit_ref:.1f} %"
        )
        return Verdict(name, False, why, scores)
    if plant == "identified":
        from amr_gym.workflow.design import paper_plant

        mag, ph = idn.frequency_mismatch(g_student, paper_plant(), np.linspace(1.0, 8.0, 50))
        scores["max_mag_err_db"] = float(np.max(np.abs(mag)))
        scores["max_phase_err_deg"] = float(np.max(np.abs(ph)))
        if scores["max_mag_err_db"] > MAX_MAG_DB or scores["max_phase_err_deg"] > MAX_PHASE_DEG:
            return Verdict(
                name,
                False,
                f"frequency response off the true plant by "
                f"{scores['max_mag_err_db']:.2f} dB / "
                f"{scores['max_phase_err_deg']:.1f} deg near crossover (allowed "
                f"{MAX_MAG_DB:g} dB / {MAX_PHASE_DEG:g} deg)",
                scores,
            )
    return Verdict(name, True, f"validation fit {fit:.1f} % (reference {fit_ref:.1f} %)", scores)


# --------------------------------------------------------------------------- entry point


def grade(path: str | Path, assignment: str | None = None, **options) -> Verdict:
    """Grade the student file at ``path`` (assignment: its folder's name by default)."""
    assignment = assignment or Path(path).resolve().parent.name
    if assignment not in ASSIGNMENTS:
        raise ValueError(
            f"unknown assignment {assignment!r}: expected one of "
            f"{', '.join(ASSIGNMENTS)} (pass --assignment)"
        )
    try:
        module = load_student(path)
    except Exception as exc:  # a student's file may fail to import in any way
        return _student_error(assignment, f"loading {path}", exc)
    if assignment == "beat_lead":
        return grade_beat_lead(module, **options)
    return grade_reidentify_noise(module, **options)


def _print_scores(verdict: Verdict) -> None:
    s = verdict.scores
    if verdict.assignment == "beat_lead" and s:
        print(f"{s['episodes']} episodes on the held-out tracks, plant {s['plant']!r}")
        print(f"{'metric':<16}{'student':>12}{'lead':>12}")
        for key in ("completed", "completion", "rms_error_px", "max_error_px", "rms_dv"):
            print(f"{key:<16}{s['student'][key]:>12.3f}{s['lead'][key]:>12.3f}")
    elif s:
        for key, value in s.items():
            print(f"{key:<24}{value}")


def main(argv: list[str] | None = None) -> int:
    """Command line: grade one file, print the scores and the verdict."""
    parser = argparse.ArgumentParser(description="Grade an amr-gym assignment.")
    parser.add_argument("student", help="path to the student's .py file")
    parser.add_argument("--assignment", choices=ASSIGNMENTS, default=None)
    args = parser.parse_args(argv)
    verdict = grade(args.student, args.assignment)
    _print_scores(verdict)
    print(verdict.line())
    return verdict.exit_code


if __name__ == "__main__":
    sys.exit(main())
