"""Regenerate the paper's Figs. 3, 4, 5, 6, 7, 11, 12 and the reproduction table.

``python -m amr_gym.workflow.paper_figures`` (or ``amr-gym paper-figures``) writes PNGs and
``README.md`` (quantity / paper / ours / difference / explanation) and ``numbers.json``
into ``results/paper/``. Everything is computed here from :mod:`amr_gym.workflow.identification`,
:mod:`amr_gym.workflow.design` and the simulator; nothing is typed in.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import control as ct
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from amr_gym import paper
from amr_gym.bench import scoring  # noqa: E402
from amr_gym.utils import atomic  # noqa: E402
from amr_gym.workflow import design, identification
from amr_gym.workflow.paper_report import PAPER_STRUCTURE, report_markdown

DPI = 100
#: Frequencies (rad/s) where identified and paper models are compared: the lead loop's
#: gain crossover (4 rad/s) and the P loop's resonance (2.7 rad/s) lie inside.
CROSSOVER_BAND = np.linspace(1.0, 8.0, 50)


# --------------------------------------------------------------------------- numbers


def model_structure(plant: str) -> dict:
    """ARMAX orders of the delay-free open loop and the latency, per plant: the paper's
    on the identified plant; on the kinematic plant one pole more (its motors' lag, 35 ms,
    is a pole inside the band once sampled) and the webcam's latency
    (``RobotParameters.latency_frames``, known from the hardware).
    """
    if plant == "kinematic":
        from amr_gym.plants.base import RobotParameters

        return {"na": 3, "nb": 3, "delay": RobotParameters().latency_frames}
    return dict(PAPER_STRUCTURE)


def identification_numbers(plant: str, seed: int = 0) -> dict:
    """Run the pipeline on ``plant`` (straight and soft-curve tracks); returns numbers and
    the soft-curve :class:`~amr_gym.workflow.identification.Identification` (for Figs. 3, 4).
    """
    out: dict[str, dict[str, Any]] = {}
    results: dict = {}
    reference = design.paper_plant()
    structure = model_structure(plant)
    for label, track in (("straight", "straight"), ("curves", None)):
        data = identification.run_experiment(plant=plant, track=track, seed=seed)
        if not data.completed:
            out[label] = {"completed": False, "samples": int(data.r.size)}
            continue
        try:
            res = identification.identify(data, **structure)
        except ValueError as exc:
            out[label] = {"completed": True, "samples": int(data.r.size), "error": str(exc)}
            continue
        results[label] = res
        paper_cl = ct.feedback(paper.K_P * design.sampled_plant(), 1)
        paper_fit = identification.fit_percent(data.y, identification.simulate(paper_cl, data.r))
        mag, ph = identification.frequency_mismatch(
            res.g_ol, reference, CROSSOVER_BAND, res.delay_s
        )
        try:  # a model far from the paper's (the dynamic plant's) can defeat the design
            m = design.margins(design.paper_lead_z() * res.hg_ol)
            redesign = _design_on(res.g_ol)
        except (ValueError, np.linalg.LinAlgError) as exc:
            out[label] = {"completed": True, "samples": int(data.r.size), "error": str(exc)}
            continue
        out[label] = {
            "completed": True,
            "samples": int(data.r.size),
            "structure": structure,
            "delay_residual": res.delay_residual,
            "a": res.armax.a.tolist(),
            "b": res.armax.b.tolist(),
            "c": res.armax.c.tolist(),
            "cl_poles_abs": np.abs(res.g_cl.poles()).tolist(),
            "cl_dc_gain": float(ct.dcgain(res.g_cl)),
            "fit_percent": res.fit_percent,
            "paper_model_fit_percent": paper_fit,
            "g_ol_num": identification.scaled(res.g_ol, paper.G_OL_DEN[0])[0].tolist(),
            "g_ol_den": identification.scaled(res.g_ol, paper.G_OL_DEN[0])[1].tolist(),
            "g_ol_poles": np.sort(res.g_ol.poles().real).tolist(),
            "max_mag_err_db": float(np.max(np.abs(mag))),
            "max_phase_err_deg": float(np.max(np.abs(ph))),
            "lead_pm_deg": m.pm_deg,
            "lead_upper_gm_db": m.upper_gm_db,
            **redesign,
        }
    return {"numbers": out, "results": results}


def _design_on(g_ol: ct.TransferFunction) -> dict:
    """The paper's design procedure (Sec. IV) repeated on an identified model."""
    try:
        lead = design.design_lead(g_ol)
    except ValueError as exc:
        return {"design_error": str(exc)}
    _, (b1, b0) = lead.paper_form()
    return {
        "p_fastest_settling_s": design.p_loop_settling(g_ol).settling_time_s,
        "design_b1": b1,
        "design_b0": b0,
        "design_pole": lead.pole,
    }


def compute_numbers(plants: list[str]) -> dict:
    """Every measured number of the reproduction (see README.md for the table)."""
    n: dict = {}
    for key, num in (("printed", paper.G_CL_NUM), ("delayed", (paper.G_CL_NUM[0], 0.0))):
        d = identification.paper_derivation(num)
        g_num, g_den = identification.scaled(d["G_ol"], paper.G_OL_DEN[0])
        n[f"derivation_{key}"] = {
            "hg_num": d["HG_ol"].num[0][0].tolist(),
            "hg_den": d["HG_ol"].den[0][0].tolist(),
            "g_ol_num": g_num.tolist(),
            "g_ol_den": g_den.tolist(),
            "g_ol_poles": np.sort(d["G_ol"].poles().real).tolist(),
        }
    zoh = design.sampled_plant()
    n["paper_g_ol_zoh"] = {"num": zoh.num[0][0].tolist(), "den": zoh.den[0][0].tolist()}
    p_cont = ct.feedback(paper.K_P * design.paper_plant(), 1)
    p_samp = ct.feedback(paper.K_P * zoh, 1)
    n["p_loop"] = {
        "cont_poles": [p_cont.poles()[0].real, abs(p_cont.poles()[0].imag)],
        "cont_settling_s": design.settling_time(p_cont.poles()),
        "fastest_settling_s": design.p_loop_settling().settling_time_s,
        "sampled_poles_abs": float(np.max(np.abs(p_samp.poles()))),
        "sampled_settling_s": design.settling_time(p_samp.poles(), paper.TS),
        "sampled_dc_gain": float(ct.dcgain(p_samp)),
        "paper_g_cl_poles_abs": float(np.max(np.abs(np.roots(paper.G_CL_DEN)))),
        "paper_g_cl_dc_gain": float(np.sum(paper.G_CL_NUM) / np.sum(paper.G_CL_DEN)),
    }
    lead = design.design_lead()
    gain, (b1, b0) = lead.paper_form()
    n["lead_design"] = {
        "k": lead.k,
        "zero": lead.zero,
        "pole": lead.pole,
        "b1": b1,
        "b0": b0,
        "poles": [complex(p) for p in design.closed_loop_poles(lead.transfer_function())],
    }
    n["paper_lead_cl_poles"] = [complex(p) for p in design.closed_loop_poles(design.paper_lead())]
    cz = design.paper_lead_z()
    n["paper_lead_z_cl_poles_s"] = [
        complex(np.log(p) / paper.TS) for p in design.closed_loop_poles(cz)
    ]
    mc = design.margins(design.paper_lead() * design.paper_plant())
    ms = design.margins(cz * zoh)
    n["margins"] = {
        "cont_pm": mc.pm_deg,
        "cont_upper_gm": mc.upper_gm_db,
        "cont_lower_gm": mc.lower_gm_db,
        "cont_wgc": float(mc.gain_crossovers[0]),
        "samp_pm": ms.pm_deg,
        "samp_upper_gm": ms.upper_gm_db,
        "samp_lower_gm": ms.lower_gm_db,
        "samp_wgc": float(ms.gain_crossovers[0]),
        "samp_wpc": float(np.max(ms.phase_crossovers)),
        "nyquist_cont": design.nyquist_encirclements(design.paper_lead() * design.paper_plant()),
        "nyquist_samp": design.nyquist_encirclements(cz * zoh),
    }
    m = design.matched_lead()
    c1, c0 = m.num[0][0] / paper.LEAD_GAIN
    n["matched"] = {"c1": float(c1), "c0": float(-c0), "p": float(-m.den[0][0][1])}
    lead_cl = ct.feedback(cz * zoh, 1)
    n["lead_sampled_dc_gain"] = float(ct.dcgain(lead_cl))
    n["identification"] = {}
    for plant in plants:
        n["identification"][plant] = identification_numbers(plant)["numbers"]
    return n


# --------------------------------------------------------------------------- figures


def _save(fig, out: Path, name: str) -> Path:
    path = out / name
    fig.tight_layout()
    atomic.save_figure(path, fig, dpi=DPI)
    plt.close(fig)
    return path


def fig3_fig4(res: identification.Identification, out: Path) -> list[Path]:
    """Fig. 3 (identification data) and Fig. 4 (measured vs. simulated closed loop)."""
    d = res.data
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(d.t, d.reference_px, lw=0.8, label="reference")
    ax.plot(d.t, d.centroid_px, lw=0.8, label="centroid (measured)")
    ax.set(
        xlabel="time [s]",
        ylabel="pixel",
        title=f"Fig. 3: P-loop identification data (K={d.gain}, plant={d.plant})",
    )
    ax.legend(loc="upper right", fontsize=8)
    paths = [_save(fig, out, "fig03_identification_data.png")]
    paper_cl = ct.feedback(paper.K_P * design.sampled_plant(), 1)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(d.t, d.centroid_px, lw=0.9, label="measured")
    ax.plot(
        d.t,
        res.closed_loop_simulation(),
        lw=0.9,
        ls="--",
        label=f"simulated, identified G_ol (fit {res.fit_percent:.0f} %)",
    )
    sim_paper = identification.simulate(paper_cl, d.r) + paper.REFERENCE_PX
    ax.plot(
        d.t,
        sim_paper,
        lw=0.7,
        ls=":",
        label=f"simulated, paper's G_ol (fit "
        f"{identification.fit_percent(d.centroid_px, sim_paper):.0f} %)",
    )
    ax.set(xlabel="time [s]", ylabel="pixel", title="Fig. 4: measured vs. simulated closed loop")
    ax.legend(loc="upper right", fontsize=7)
    paths.append(_save(fig, out, "fig04_model_vs_measured.png"))
    return paths


def _locus(num: np.ndarray, den: np.ndarray, gains: np.ndarray) -> np.ndarray:
    padded = np.concatenate([np.zeros(den.size - num.size), num])
    return np.array([np.sort_complex(np.roots(den + k * padded)) for k in gains])


def fig5(out: Path) -> Path:
    """Root locus of ``K G_ol(s)`` with the open-loop poles (black squares)."""
    g = design.paper_plant()
    num, den = np.asarray(g.num[0][0]), np.asarray(g.den[0][0])
    locus = _locus(num, den, np.geomspace(1e-6, 3e-3, 600))
    best = design.p_loop_settling()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(locus.real, locus.imag, "b.", ms=1.5)
    ax.plot(g.poles().real, g.poles().imag, "ks", label="open-loop poles")
    at = design.closed_loop_poles(paper.K_P * ct.tf([1], [1]), g)
    ax.plot(at.real, at.imag, "r^", label=f"K = {paper.K_P}")
    ax.axvline(
        best.best_poles[0].real,
        color="g",
        ls=":",
        label=f"Re s = {best.best_poles[0].real:.3f}: t_s = {best.settling_time_s:.1f} s",
    )
    ax.set(
        xlabel="Re s", ylabel="Im s", title="Fig. 5: root locus, proportional gain", xlim=(-2, 1.2)
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, out, "fig05_root_locus_p.png")


def fig6(out: Path) -> Path:
    """Root locus of ``k (s + 2)/(s + 10) G_ol(s)`` with the poles at the paper's gain."""
    g = design.paper_plant()
    shape = ct.tf([paper.LEAD_S_NUM[0], paper.LEAD_S_NUM[1]], list(paper.LEAD_S_DEN)) * g
    num, den = np.asarray(shape.num[0][0]), np.asarray(shape.den[0][0])
    locus = _locus(num, den, np.geomspace(1e-6, 0.1, 800))
    at = design.closed_loop_poles(design.paper_lead(), g)
    target = design.desired_poles()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(locus.real, locus.imag, "b.", ms=1.5)
    ax.plot(shape.poles().real, shape.poles().imag, "kx", label="open-loop poles")
    ax.plot(shape.zeros().real, shape.zeros().imag, "ko", mfc="none", label="zero")
    ax.plot(at.real, at.imag, "ks", label=f"closed loop, K = {paper.LEAD_GAIN}")
    ax.plot(
        [target.real] * 2,
        [target.imag, -target.imag],
        "g*",
        ms=9,
        label="spec: tau 0.5 s, zeta 0.7",
    )
    ax.set(
        xlabel="Re s",
        ylabel="Im s",
        title="Fig. 6: root locus with the lead",
        xlim=(-12, 2),
        ylim=(-8, 8),
    )
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _save(fig, out, "fig06_root_locus_lead.png")


def fig7(out: Path) -> Path:
    """Bode diagram of the lead loop, continuous and sampled, with the margins."""
    omega = np.geomspace(0.01, 0.99 * math.pi / paper.TS, 800)
    loops = {
        "continuous G_c(s) G_ol(s)": design.paper_lead() * design.paper_plant(),
        "sampled G_c(z) HG_ol(z)": design.paper_lead_z() * design.sampled_plant(),
    }
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(6.5, 5.5), sharex=True)
    for label, loop in loops.items():
        resp = ct.frequency_response(loop, omega)
        mag = np.abs(resp.complex).reshape(-1)
        phase = np.unwrap(np.angle(resp.complex).reshape(-1))
        phase = np.degrees(phase) - 360.0 * np.round((np.degrees(phase[0]) + 180.0) / 360.0)
        m = design.margins(loop)
        text = f"PM {m.pm_deg:.1f} deg, GM {m.lower_gm_db:.1f} / {m.upper_gm_db:.1f} dB"
        ax_m.semilogx(omega, 20 * np.log10(mag), label=f"{label}: {text}")
        ax_p.semilogx(omega, phase, label=label)
    ax_m.axhline(0, color="k", lw=0.5)
    ax_p.axhline(-180, color="k", lw=0.5)
    ax_m.set(ylabel="magnitude [dB]", title="Fig. 7: open-loop Bode, lead with K = 0.0015")
    ax_p.set(xlabel="frequency [rad/s]", ylabel="phase [deg]")
    ax_m.legend(fontsize=7)
    ax_m.grid(alpha=0.3, which="both")
    ax_p.grid(alpha=0.3, which="both")
    return _save(fig, out, "fig07_bode_lead.png")


def fig11_fig12(out: Path, plant: str) -> tuple[list[Path], dict]:
    """Fig. 11 (a lap of the competition track with the lead) and Fig. 12 (reference step,
    lead vs. P), from the simulator via :mod:`amr_gym.workflow.experiments`.
    """
    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.workflow import experiments

    episode = experiments.competition_lap(LeadCompensator(), plant=plant, name="lead")
    t = np.arange(episode.centroid_px.size) * paper.TS
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(t, episode.centroid_px, lw=0.8)
    ax.axhline(paper.REFERENCE_PX, color="k", lw=0.5)
    ax.set(
        xlabel="time [s]",
        ylabel="centroid [pixel]",
        title=f"Fig. 11: one lap of 'competition' with the lead (reference 160, {plant})",
    )
    paths = [_save(fig, out, "fig11_lap_lead.png")]
    numbers: dict[str, Any] = {
        "lap_completed": bool(episode.row["completed"]),
        "lap_rms_error_px": float(episode.row["rms_error_px"]),
    }
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for ctrl in (PController(), LeadCompensator()):
        t, centroid, reference, metrics = experiments.reference_step(
            ctrl, plant=plant, name=ctrl.name
        )
        ax.plot(
            t,
            centroid,
            lw=0.9,
            label=f"{ctrl.name}: settling "
            f"{metrics.settling_time_s:.1f} s, overshoot {metrics.overshoot_pct:.0f} %",
        )
        numbers[f"step_{ctrl.name}"] = {k: float(v) for k, v in vars(metrics).items()}
    ax.plot(t, reference, "k--", lw=0.7, label="reference")
    ax.set(
        xlabel="time [s]",
        ylabel="centroid [pixel]",
        title="Fig. 12: reference step, lead vs. proportional",
    )
    ax.legend(fontsize=7)
    paths.append(_save(fig, out, "fig12_step_lead_vs_p.png"))
    return paths, numbers


# --------------------------------------------------------------------------- report


def _jsonable(obj):
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def generate(out: str | Path = "results/paper", plant: str | None = None) -> list[Path]:
    """Write every figure, ``numbers.json`` and ``README.md`` into ``out``.

    ``plant`` is the plant of Figs. 3, 4, 11, 12 (default: the env's default, the one
    that stands in for the real robot); the identification table covers every plant.
    """
    from amr_gym.bench.protocol import default_plant
    from amr_gym.envs.amr_track import PLANTS

    plant = plant or default_plant()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    numbers = compute_numbers(list(PLANTS))
    numbers["figure_plant"] = plant
    ident = identification_numbers(plant)["results"]
    paths = []
    if "curves" in ident:
        paths += fig3_fig4(ident["curves"], out)
    paths += [fig5(out), fig6(out), fig7(out)]
    more, numbers["fig11_12"] = fig11_fig12(out, plant)
    paths += more
    scoring.write_atomic(out / "numbers.json", json.dumps(_jsonable(numbers), indent=1))
    names = [p.name for p in paths]
    scoring.write_atomic(out / "README.md", report_markdown(numbers, names))
    return paths + [out / "numbers.json", out / "README.md"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    parser.add_argument("--out", default="results/paper", help="output folder")
    parser.add_argument(
        "--plant",
        default=None,
        help="plant for Figs. 3, 4, 11, 12 (amr_gym.plants.PLANTS; default: the env's default)",
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m amr_gym.workflow.paper_figures``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    for path in generate(args.out, args.plant):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
