"""Grade a folder of submissions in parallel: ``grade --batch submissions/``.

A submission is ``submissions/<student>.py`` or ``submissions/<student>/student.py``. Each
is graded in a worker process (at most ``--workers``, default 2: the shared machine has 2
cores), which starts the student's sandbox; the lead's reference runs and the hidden
robot's reference identification are computed once per worker (cached). Writes
``<out>/grades.csv`` (one row per student) and ``<out>/<student>.md`` with its figure.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
from pathlib import Path

from amr_gym.classroom import report


def submissions(folder: str | Path) -> dict[str, Path]:
    """Student name -> file, sorted by name.

    Raises:
        FileNotFoundError: if ``folder`` is not a directory or holds no submission.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no submissions folder at {folder}")
    found = {p.stem: p for p in folder.glob("*.py") if not p.name.startswith("_")}
    found.update({p.parent.name: p for p in folder.glob("*/student.py")})
    if not found:
        raise FileNotFoundError(
            f"{folder} holds no submission (<student>.py or <student>/student.py)"
        )
    return dict(sorted(found.items()))


def _init_worker() -> None:
    from amr_gym.classroom.sandbox import harden_grader_process

    harden_grader_process()


def _grade_one(grade, student: str, path: str, assignment: str, secret, options: dict, out: str):
    verdict = grade(path, assignment, secret=secret, **options)
    report.write_student_report(out, student, verdict)
    return report.csv_row(student, verdict)


def grade_folder(
    grade,
    folder: str | Path,
    assignment: str,
    secret,
    out: str | Path,
    *,
    workers: int = 2,
    options: dict | None = None,
    allow_unsandboxed: bool = False,
) -> list[dict]:
    """Grade every submission in ``folder`` with ``grade`` (a module-level function, as
    :func:`amr_gym.classroom.grade.grade`); write the CSV and reports; return the rows.

    Raises:
        SandboxUnavailable: graded mode where the OS sandbox cannot run, unless
            ``allow_unsandboxed`` (checked once, before any worker starts).
    """
    from tqdm.auto import tqdm

    from amr_gym.classroom import namespaces

    if not 1 <= workers <= 8:
        raise ValueError(f"workers must be in [1, 8], got {workers!r}")
    found = submissions(folder)
    options = dict(options or {})
    if assignment != "beat_lead":
        options = {}
    options["allow_unsandboxed"] = allow_unsandboxed
    ok, why = namespaces.availability()
    if not ok and secret is not None and not allow_unsandboxed:
        raise namespaces.SandboxUnavailable(
            f"graded mode needs the OS sandbox, and it cannot run here: {why} "
            "(--allow-unsandboxed grades anyway; the verdicts then say so)"
        )
    Path(out).mkdir(parents=True, exist_ok=True)
    ctx = multiprocessing.get_context("spawn")  # workers start clean, not as forks
    rows: dict[str, dict] = {}
    with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker) as pool:
        futures = {
            pool.submit(
                _grade_one, grade, name, str(p), assignment, secret, options, str(out)
            ): name
            for name, p in found.items()
        }
        for fut in tqdm(cf.as_completed(futures), total=len(futures), desc="grading"):
            name = futures[fut]
            try:
                rows[name] = fut.result()
            except Exception as exc:  # a grader fault for one student must not stop all
                rows[name] = {
                    "student": name,
                    "assignment": assignment,
                    "verdict": "FAIL",
                    "error": 1,
                    "reason": f"grader error: {type(exc).__name__}: {exc}",
                }
    ordered = [rows[name] for name in found]
    report.write_csv(Path(out) / "grades.csv", ordered)
    return ordered
