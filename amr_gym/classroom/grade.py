"""Autograder of the classroom assignments (command line and :func:`grade`).

Usage (from the repository root)::

    python -m amr_gym.classroom.grade assignments/beat_lead/student.py
    python -m amr_gym.classroom.grade my_file.py --assignment beat_lead --secret-file ~/s.txt
    python -m amr_gym.classroom.grade my_file.py --secret-fd 3 3< ~/s.txt
    python -m amr_gym.classroom.grade --batch submissions/ --assignment beat_lead --out out/

The student's file runs in a sandboxed process (:mod:`~amr_gym.classroom.sandbox`) behind
an OS boundary (:mod:`~amr_gym.classroom.namespaces`), one per hidden episode; the
episodes, the robot and the logged data come from the instructor's secret
(:mod:`~amr_gym.classroom.secret`; ``--secret-file``, ``--secret-fd``, or, with a loud
warning, ``$AMR_GYM_GRADER_SECRET``); without a secret the grader runs in *practice mode*
on public tracks and says so in its verdict. Graded mode refuses to run where the OS
sandbox cannot (:class:`~amr_gym.classroom.namespaces.SandboxUnavailable`) unless the
instructor passes ``--allow-unsandboxed``; the verdict then says ``unsandboxed``. The bar:
:mod:`~amr_gym.classroom.criteria` (``beat_lead``) and
:mod:`~amr_gym.classroom.reidentify` (``reidentify_noise``).

The verdict line is ``VERDICT: PASS|FAIL (<assignment>, graded|practice[, unsandboxed]):
<reasons>``; the exit code 0 for a pass, 1 for a fail, 2 when the student's code could
not be loaded, crashed, hung or answered garbage (a FAIL too: it never passes), or the
grader could not run (a malformed secret, no sandbox).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

from amr_gym.classroom import criteria as crit
from amr_gym.classroom import namespaces
from amr_gym.classroom import reidentify as reid
from amr_gym.classroom import secret as hidden
from amr_gym.classroom.sandbox import ROOT, Limits, Sandbox, StudentError

ASSIGNMENTS = ("beat_lead", "reidentify_noise")


@dataclass
class Verdict:
    """What the grader decided, and why."""

    assignment: str
    passed: bool
    reason: str
    scores: dict = field(default_factory=dict)
    error: bool = False
    mode: str = "graded"
    reasons: list[str] = field(default_factory=list)
    traces: dict = field(default_factory=dict, repr=False)
    sandboxed: bool = True

    @property
    def exit_code(self) -> int:
        """0 pass, 1 fail, 2 error in the student's code."""
        return 2 if self.error else (0 if self.passed else 1)

    @property
    def word(self) -> str:
        """PASS or FAIL (a broken submission is a FAIL, with ``error`` set)."""
        return "PASS" if self.passed else "FAIL"

    def line(self) -> str:
        """The verdict line."""
        how = "" if self.sandboxed else ", unsandboxed"
        return f"VERDICT: {self.word} ({self.assignment}, {self.mode}{how}): {self.reason}"


def _verdict(assignment: str, mode: str, outcome: crit.Outcome, passed_reason: str) -> Verdict:
    if outcome.error is not None:
        reason = outcome.reasons[0]
        return Verdict(assignment, False, reason, outcome.scores, True, mode, outcome.reasons)
    if outcome.reasons:
        reason = "; ".join(outcome.reasons)
        return Verdict(assignment, False, reason, outcome.scores, False, mode, outcome.reasons)
    if mode == "practice":
        passed_reason += " (practice mode, public data: not a grade)"
    return Verdict(assignment, True, passed_reason, outcome.scores, False, mode, [])


def grade_beat_lead(
    path,
    secret: hidden.Secret | None,
    *,
    n_tracks: int = 6,
    n_seeds: int = 2,
    max_steps: int | None = None,
    criteria: crit.Criteria | None = None,
    limits: Limits | None = None,
    sandboxed: bool | None = None,
) -> Verdict:
    """Grade a ``make_controller()`` file on the hidden (or practice) episodes, each in a
    sandbox of its own, in the secret's order (:func:`~.criteria.episode_order`).
    """
    criteria, limits = criteria or crit.Criteria(), limits or Limits()
    episodes = crit.beat_lead_episodes(secret, n_tracks, n_seeds)
    outcome = crit.grade_beat_lead(
        path,
        episodes,
        criteria=criteria,
        limits=limits,
        max_steps=max_steps,
        order=crit.episode_order(secret, episodes),
        sandboxed=sandboxed,
    )
    mode = "graded" if secret is not None else "practice"
    s = outcome.scores
    ok = ""
    if s:
        ok = (
            f"RMS error {s['student_rms_error_px']:.2f} px < lead's "
            f"{s['lead_rms_error_px']:.2f} px on {len(episodes)} {_where(mode)} episodes, "
            f"effort {s['effort_ratio']:.2f} x lead, smoothness {s['smoothness_ratio']:.2f} x"
        )
    verdict = _verdict("beat_lead", mode, outcome, ok)
    verdict.traces = outcome.traces
    return verdict


def _where(mode: str) -> str:
    return "hidden" if mode == "graded" else "public practice"


def grade_reidentify(
    path,
    secret: hidden.Secret | None,
    *,
    criteria: crit.Criteria | None = None,
    limits: Limits | None = None,
    with_reference: bool = True,
    sandboxed: bool | None = None,
) -> Verdict:
    """Grade an ``identify(data)`` file against the hidden robot's true ``G_ol``."""
    criteria, limits = criteria or crit.Criteria(), limits or Limits()
    mode = "graded" if secret is not None else "practice"
    plant = reid.hidden_plant(secret)
    truth = plant.transfer_function()
    if with_reference:
        data, ref_db, ref_deg = reid.reference(plant)
    else:
        data, ref_db, ref_deg = reid.run_experiment(plant), float("nan"), float("nan")
    scores: dict[str, float | list[complex]] = {"reference_db": ref_db, "reference_deg": ref_deg}
    try:
        with Sandbox(path, "reidentify_noise", limits, sandboxed=sandboxed) as box:
            answer = box.request(
                {"op": "identify", "data": reid.data_message(data)},
                limits.identify_s,
                "identify(data)",
            )
        g = reid.as_model(answer)
    except (StudentError, ValueError) as exc:
        outcome = crit.Outcome([str(exc)], scores, error=str(exc))
        return _verdict("reidentify_noise", mode, outcome, "")
    db, deg = reid.model_errors(g, truth)
    scores.update(model_db=db, model_deg=deg, student_poles=[complex(p) for p in g.poles()])
    reasons = []
    if not (db <= criteria.max_model_db and deg <= criteria.max_model_deg):
        ref = "" if not with_reference else f"; the reference pipeline: {ref_db:.2f} dB"
        reasons.append(
            f"model error vs the robot's true linearisation {db:.1f} dB / {deg:.1f} deg > "
            f"{criteria.max_model_db:g} dB / {criteria.max_model_deg:g} deg allowed "
            f"over {reid.BAND[0]:g}-{reid.BAND[-1]:g} rad/s{ref}"
        )
    ok = (
        f"model within {db:.2f} dB / {deg:.1f} deg of the {_where(mode)} robot's true "
        f"G_ol over {reid.BAND[0]:g}-{reid.BAND[-1]:g} rad/s"
    )
    verdict = _verdict("reidentify_noise", mode, crit.Outcome(reasons, scores), ok)
    verdict.traces = {"truth": truth, "model": g}
    return verdict


def grade(
    path: str | Path,
    assignment: str | None = None,
    *,
    secret: hidden.Secret | None = None,
    allow_unsandboxed: bool = False,
    **options,
) -> Verdict:
    """Grade the student file at ``path`` (assignment: its folder's name by default).

    The student's code runs in the OS sandbox where it can; where it cannot, graded mode
    (a ``secret``) refuses unless ``allow_unsandboxed`` (the verdict then says so), and
    practice mode runs without it. ``options`` go to :func:`grade_beat_lead` or
    :func:`grade_reidentify`.

    Raises:
        namespaces.SandboxUnavailable: graded mode without the sandbox and without
            ``allow_unsandboxed``, or a secret file the sandbox could read.
    """
    assignment = assignment or Path(path).resolve().parent.name
    if assignment not in ASSIGNMENTS:
        raise ValueError(
            f"unknown assignment {assignment!r}: expected one of "
            f"{', '.join(ASSIGNMENTS)} (pass --assignment)"
        )
    if not Path(path).is_file():
        raise FileNotFoundError(f"no student file at {path}")
    available, why = namespaces.availability()
    sandboxed = options.pop("sandboxed", None)
    sandboxed = available if sandboxed is None else bool(sandboxed)
    if not sandboxed and available:
        why = "sandboxed=False was asked"
    if not sandboxed and secret is not None and not allow_unsandboxed:
        raise namespaces.SandboxUnavailable(
            f"graded mode runs the student's code in the OS sandbox, and it cannot run here: "
            f"{why}. An instructor who accepts that the student's code can then read the "
            "grading user's files and processes passes --allow-unsandboxed "
            "(allow_unsandboxed=True); the verdict then says 'unsandboxed'"
        )
    if sandboxed and secret is not None and secret.path is not None:
        mount, _ = namespaces.submission_mount(Path(path))
        namespaces.check_not_exposed(secret.path, ROOT, mount)
    if assignment == "beat_lead":
        verdict = grade_beat_lead(path, secret, sandboxed=sandboxed, **options)
    else:
        verdict = grade_reidentify(path, secret, sandboxed=sandboxed, **options)
    verdict.sandboxed = sandboxed
    return verdict


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="Grade amr-gym assignments.")
    p.add_argument("student", nargs="?", help="path to the student's .py file")
    p.add_argument("--assignment", choices=ASSIGNMENTS, default=None)
    p.add_argument("--secret-file", default=None, help="the secret, in a chmod-600 file")
    p.add_argument(
        "--secret-fd",
        type=int,
        default=None,
        help="read the secret from this open file descriptor (e.g. --secret-fd 3 3<FILE)",
    )
    p.add_argument(
        "--allow-unsandboxed",
        action="store_true",
        help="grade even where the kernel refuses the OS sandbox (the verdict says so)",
    )
    p.add_argument("--batch", default=None, help="grade every submission in this folder")
    p.add_argument("--out", default="results/grades", help="batch: CSV and reports here")
    p.add_argument("--workers", type=int, default=2, help="batch: parallel graders")
    p.add_argument("--tracks", type=int, default=6, help="beat_lead: hidden tracks")
    p.add_argument("--seeds", type=int, default=2, help="beat_lead: seeds per track")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command line: grade one file (print scores and verdict) or a folder."""
    from amr_gym.classroom import batch, report
    from amr_gym.classroom.sandbox import harden_grader_process

    args = _parser().parse_args(argv)
    if (args.student is None) == (args.batch is None):
        print("give either a student file or --batch FOLDER", file=sys.stderr)
        return 2
    harden_grader_process()
    try:
        secret = hidden.load_secret(args.secret_file, fd=args.secret_fd)
    except (hidden.SecretError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if secret is None:
        print(
            "PRACTICE MODE: no secret (--secret-file or --secret-fd); grading on "
            "public tracks and a public robot, not a grade"
        )
    sandboxed, why = namespaces.availability()
    if not sandboxed:
        if secret is not None and not args.allow_unsandboxed:
            print(
                f"error: graded mode needs the OS sandbox, and it cannot run here: {why}. "
                "Pass --allow-unsandboxed to grade anyway: the student's code can then read "
                "the grading user's files and processes, and every verdict says "
                "'unsandboxed'",
                file=sys.stderr,
            )
            return 2
        print(f"UNSANDBOXED: {why}; the student's code runs as the grading user")
    options = {"n_tracks": args.tracks, "n_seeds": args.seeds}
    if args.batch is not None:
        assignment = args.assignment or Path(args.batch).resolve().name
        if assignment not in ASSIGNMENTS:
            print(f"pass --assignment (one of {', '.join(ASSIGNMENTS)}) for {args.batch}")
            return 2
        from amr_gym.classroom.grade import grade as by_name  # picklable even from __main__

        try:
            rows = batch.grade_folder(
                by_name,
                args.batch,
                assignment,
                secret,
                args.out,
                workers=args.workers,
                options=options,
                allow_unsandboxed=args.allow_unsandboxed,
            )
        except namespaces.SandboxUnavailable as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        for row in rows:
            print(f"{row['student']:<24}{row['verdict']:<6}{row['reason']}")
        print(f"wrote {Path(args.out) / 'grades.csv'} and {len(rows)} reports")
        return 0
    assignment = args.assignment or Path(args.student).resolve().parent.name
    opts = options if assignment == "beat_lead" else {}
    opts["allow_unsandboxed"] = args.allow_unsandboxed
    try:
        verdict = grade(args.student, args.assignment, secret=secret, **opts)
    except namespaces.SandboxUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.score_table(verdict))
    print(verdict.line())
    return verdict.exit_code


if __name__ == "__main__":
    sys.exit(main())
