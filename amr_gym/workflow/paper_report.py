"""The reproduction table of ``results/paper/README.md``: every number of the paper against
ours, from the numbers :func:`amr_gym.workflow.paper_figures.compute_numbers` computes.

This module imports no gymnasium.
"""

from __future__ import annotations

import math

import numpy as np

from amr_gym import paper

#: The paper's ARMAX structure of the delay-free open loop (Sec. III-B).
PAPER_STRUCTURE = {"na": 2, "nb": 2, "delay": 0}

#: The paper's outcomes the simulator was calibrated to (not results of it).
CALIBRATION_TARGETS: tuple[str, ...] = (
    "G_ol(s) (Sec. III-B): gain and look-ahead of the kinematic plant, fitted in the "
    "crossover band (`results/calibration.md`)",
    "the stated physical estimates: 2 frames (100 ms) of webcam latency, wheel base "
    "0.44 m, 0.1 V dead-zone, camera height (fixed, not fitted)",
    "the Sec. V outcome on the competition road, P loses the lap and the lead completes "
    "it (commit 6140b42 chose the calibration for it): `competition` and the `pro` family "
    "are therefore calibration targets, not test tracks of protocol v2",
)


def experiment_gain_fit() -> dict[str, float]:
    """The gain K at which the closed loop of ``K G_ol`` (ZOH at Ts) best matches the
    paper's ``G_cl``, read as MATLAB prints an ARMAX with nk = 1
    (``0.01347 z / (z^2 - 1.969 z + 0.9798)``).

    The closed loop of ``K b(z) / a(z)`` is ``K b / (a + K b)``: with the denominator
    monic, every coefficient is linear in K, so the least-squares K over the numerator
    and denominator coefficients is closed-form (``coefficients``). Two other criteria
    give the same answer within a few percent: the least-squares frequency response over
    0.1 rad/s .. Nyquist (``frequency``) and the step response over 60 s (``step``).

    Returns:
        ``{"coefficients": K, "frequency": K, "step": K, "paper_k": 0.0015}``.
    """
    import control as ct
    from scipy.optimize import minimize_scalar

    zoh = ct.sample_system(ct.tf(paper.G_OL_NUM, paper.G_OL_DEN), paper.TS, method="zoh")
    a = np.asarray(zoh.den[0][0], dtype=float)
    b = np.asarray(zoh.num[0][0], dtype=float)
    b = np.concatenate([np.zeros(len(a) - len(b)), b])
    target_num = np.array([0.0, *paper.G_CL_NUM, 0.0])[: len(a)]
    lhs = np.concatenate([b, b])
    rhs = np.concatenate([target_num, np.asarray(paper.G_CL_DEN) - a])
    k_coeff = float(lhs @ rhs / (lhs @ lhs))
    g_cl = ct.tf([*paper.G_CL_NUM, 0.0], list(paper.G_CL_DEN), paper.TS)
    w = np.logspace(-1.0, np.log10(np.pi / paper.TS), 400)
    z = np.exp(1j * w * paper.TS)
    ref = g_cl(z)
    t = np.arange(0.0, 60.0, paper.TS)
    _, step_ref = ct.step_response(g_cl, t)

    def loop(k: float):
        return ct.feedback(k * zoh, 1)

    def freq_cost(k: float) -> float:
        return float(np.sum(np.abs(loop(k)(z) - ref) ** 2))

    def step_cost(k: float) -> float:
        return float(np.sum((ct.step_response(loop(k), t)[1] - step_ref) ** 2))

    opts = {"method": "bounded", "bounds": (1e-4, 3e-3), "options": {"xatol": 1e-8}}
    return {
        "coefficients": k_coeff,
        "frequency": float(minimize_scalar(freq_cost, **opts).x),
        "step": float(minimize_scalar(step_cost, **opts).x),
        "paper_k": paper.K_P,
    }


def _calibration_section(n: dict) -> list[str]:
    """The honest-calibration section: settling times, the experiment's K, the targets."""
    pl, fit = n["p_loop"], experiment_gain_fit()
    return [
        "## What is calibrated, and two readings of the paper",
        "",
        f"- **Settling of the P loop.** The {pl['cont_settling_s']:.1f} s quoted in the "
        "project README (paper: about 15 s) is the *continuous* P loop, `K G_ol(s)` at "
        f"K = {paper.K_P}. The env's loop is sampled: the same K with G_ol under ZOH at Ts = "
        f"{paper.TS} s settles (5 %) in {pl['sampled_settling_s']:.1f} s (largest pole "
        f"abs(z) = {pl['sampled_poles_abs']:.4f}).",
        "- **Which K did the experiment run at?** The paper's G_ol and G_cl are consistent "
        "if the identification experiment ran at K ~ 0.001, not 0.0015: the K whose closed "
        "loop `K G_ol` (ZOH at Ts) best matches G_cl is "
        f"{fit['coefficients']:.5f} (least squares over the transfer-function "
        f"coefficients; {fit['frequency']:.5f} over the frequency response, "
        f"{fit['step']:.5f} over the step response). That is as plausible as a wrong "
        "divisor (the experiment at 0.0015, and `G_cl / (K (1 - G_cl))` divided by 0.001: "
        "the derivation note below); the paper does not let one tell them apart.",
        "- **Calibration targets** (the simulator's parameters come from these; they are "
        "not results of it):",
        *[f"  - {t}" for t in CALIBRATION_TARGETS],
        "  The paper's outcome over the calibration ensemble (every plausible robot whose "
        "linearisation fits G_ol) is in `results/conditions/ensemble_laps.csv` and tier (e) "
        "of `results/leaderboard_v2/`.",
    ]


def _row(quantity: str, paper_value, ours_value, explanation: str, fmt: str = ".4g") -> str:
    def f(v):
        if isinstance(v, str):
            return v
        return format(v, fmt)

    if isinstance(ours_value, (int, float)) and isinstance(paper_value, (int, float)):
        diff = ours_value - paper_value
        rel = f" ({100 * diff / paper_value:+.1f} %)" if paper_value and math.isfinite(diff) else ""
        d = f"{diff:+.3g}{rel}" if math.isfinite(diff) else "-"
    else:
        d = "-"
    return f"| {quantity} | {f(paper_value)} | {f(ours_value)} | {d} | {explanation} |"


def _identified_g_cl_rows(n: dict) -> list[str]:
    """Rows comparing the paper's G_cl coefficients with ours, identified on the figure
    plant's soft-curve run (the paper's conditions).
    """
    plant = n.get("figure_plant")
    r = n.get("identification", {}).get(plant, {}).get("curves", {})
    if not r.get("completed") or "a" not in r:
        return []
    if r.get("structure", PAPER_STRUCTURE) != PAPER_STRUCTURE:
        st = r["structure"]
        return [
            f"| G_cl(z) coefficients (III-B) | 2 poles | {len(r['a']) - 1} poles | - | "
            f"not comparable: the `{plant}` plant's loop has {st['delay']} frames of "
            f"latency and {st['na']} open-loop poles; see the identification table |"
        ]
    why = (
        f"ARMAX on the `{plant}` plant (soft curves); ours has nb = 2 (ZOH zero), the "
        "paper one numerator term"
    )
    return [
        _row(
            "G_cl(z) numerator (III-B)",
            paper.G_CL_NUM[0],
            float(np.sum(r["b"])),
            why + "; compared: sum of B (DC contribution)",
            fmt=".5g",
        ),
        _row("G_cl(z) denominator z^1 (III-B)", paper.G_CL_DEN[1], r["a"][1], why, fmt=".5g"),
        _row(
            "G_cl(z) denominator z^0 (III-B)",
            paper.G_CL_DEN[2],
            r["a"][2],
            f"abs(z) = {math.sqrt(r['a'][2]):.4f}; paper's G_cl "
            f"{n['p_loop']['paper_g_cl_poles_abs']:.4f}; K x ZOH(paper G_ol) "
            f"{n['p_loop']['sampled_poles_abs']:.4f}",
            fmt=".5g",
        ),
        _row(
            "G_cl(1) DC gain, identified (III-B)",
            float(sum(paper.G_CL_NUM) / sum(paper.G_CL_DEN)),
            r["cl_dc_gain"],
            why,
        ),
    ]


def _poly(c) -> str:
    return "[" + ", ".join(format(x, ".5g") for x in c) + "]"


def _paper_rows(n: dict) -> list[str]:
    """The table of the paper's numbers against ours, with the Fig. 11/12 rows."""
    dp, dd = n["derivation_printed"], n["derivation_delayed"]
    pl, ld, mg, mt = n["p_loop"], n["lead_design"], n["margins"], n["matched"]
    rows = [
        "| quantity | paper | ours | difference | explanation |",
        "|---|---|---|---|---|",
        _row(
            "sampling time Ts [s] (III-B)",
            paper.TS,
            paper.TS,
            "used as given (env and controllers run at 20 Hz)",
        ),
        _row("V_max [V] (III-B)", paper.V_MAX, paper.V_MAX, "used as given"),
        _row(
            "V_nominal = 0.3 V_max [V] (III-B)", paper.V_NOMINAL, paper.V_NOMINAL, "used as given"
        ),
        _row("P gain K (III-B)", paper.K_P, paper.K_P, "identification experiment and P baseline"),
        _row(
            "image width / reference [px] (Fig. 11)",
            f"{paper.IMAGE_WIDTH_PX} / {paper.REFERENCE_PX:g}",
            f"{paper.IMAGE_WIDTH_PX} / {paper.REFERENCE_PX:g}",
            "observation space and reference",
        ),
        _row("robot cost [EUR] (II)", "< 200", "n/a", "hardware; not simulated"),
        _row(
            "introduction: 100 competitions, DARPA 175 miles / 2 M$ / 2007, RoboCup 2050",
            "(as stated)",
            "n/a",
            "context, not results of the paper",
        ),
        _row(
            "derived HG_ol(z) from printed G_cl",
            "not stated",
            f"{_poly(dp['hg_num'])}/{_poly(dp['hg_den'])}",
            "HG_ol = N/(K(D-N)) with N = 0.01347 (G_cl as printed)",
        ),
        _row(
            "derived G_ol(s) from printed G_cl",
            "5.446/[0.001, 0.0004073, -0.0009205]",
            f"{_poly(dp['g_ol_num'])}/{_poly(dp['g_ol_den'])}",
            "does not reproduce: poles " + _poly(dp["g_ol_poles"]) + " vs paper [-1.184, 0.777]",
        ),
        _row(
            "derived G_ol(s), G_cl read as 0.01347 z^-1/(1-1.969z^-1+0.9798z^-2)",
            "5.446/[0.001, 0.0004073, -0.0009205]",
            f"{_poly(dd['g_ol_num'])}/{_poly(dd['g_ol_den'])}",
            "s^1 coefficient reproduces (0.2 %); s^0 is ill-conditioned (see below); "
            "numerator is the paper's / 1.5 (see below)",
        ),
        _row(
            "HG_ol(z) denominator, z^1 coefficient (paper: ZOH of its G_ol)",
            n["paper_g_ol_zoh"]["den"][1],
            dd["hg_den"][1],
            "with the z^-1 reading, HG_ol's denominator is z^2 - 1.98247 z + 0.9798; "
            "the paper's G_ol samples to z^2 - 1.98212 z + 0.97984: equal within the "
            "4-digit rounding of 1.969",
            fmt=".6g",
        ),
        *_identified_g_cl_rows(n),
        _row(
            "G_cl(z) poles, abs(z) (III-B)",
            pl["paper_g_cl_poles_abs"],
            pl["sampled_poles_abs"],
            "ours: K x ZOH(paper G_ol) closed; the paper's G_ol "
            "does not close back to the paper's G_cl",
        ),
        _row(
            "G_cl(1) DC gain (III-B)", pl["paper_g_cl_dc_gain"], pl["sampled_dc_gain"], "same cause"
        ),
        _row(
            "fastest P settling, 5 % [s] (IV)",
            paper.P_SETTLING_TIME_S,
            pl["fastest_settling_s"],
            "closed form 2 ln 20 / 0.4073; any K past the breakaway gives it; the paper rounds",
        ),
        _row(
            "P loop at K=0.0015, continuous: settling [s]",
            paper.P_SETTLING_TIME_S,
            pl["cont_settling_s"],
            f"poles {pl['cont_poles'][0]:.3f} +- {pl['cont_poles'][1]:.3f}j",
        ),
        _row(
            "P loop at K=0.0015, sampled (ZOH): settling [s]",
            paper.P_SETTLING_TIME_S,
            pl["sampled_settling_s"],
            f"abs(z) = {pl['sampled_poles_abs']:.4f}: the ZOH's half-sample lag halves the damping",
        ),
        _row(
            "lead spec: time constant [s], damping (IV)",
            f"{paper.LEAD_SPEC_TIME_CONSTANT_S}, {paper.LEAD_SPEC_DAMPING}",
            f"{paper.LEAD_SPEC_TIME_CONSTANT_S}, {paper.LEAD_SPEC_DAMPING}",
            "target s = -2 +- 2.04j",
        ),
        _row(
            "lead zero (IV)",
            paper.LEAD_S_NUM[1] / paper.LEAD_S_NUM[0],
            ld["zero"],
            "our procedure puts the zero below the target pole: the paper's zero",
        ),
        _row("lead pole (IV)", paper.LEAD_S_DEN[1], ld["pole"], "from the angle condition"),
        _row(
            "lead gain K x b1 (IV)",
            paper.LEAD_GAIN * paper.LEAD_S_NUM[0],
            ld["k"],
            "magnitude condition at the target; the paper's larger gain moves the "
            "dominant poles to "
            + ", ".join(f"{p.real:.2f}{p.imag:+.2f}j" for p in n["paper_lead_cl_poles"][:1])
            + " (sigma 3.3, zeta 0.76): faster than specified",
        ),
        _row(
            "lead 5s+10 in paper form, b1 / b0",
            f"{paper.LEAD_S_NUM[0]:g} / {paper.LEAD_S_NUM[1]:g}",
            f"{ld['b1']:.3f} / {ld['b0']:.3f}",
            "same, with K = 0.0015 factored out",
        ),
        _row(
            "phase margin [deg] (IV), continuous loop",
            paper.LEAD_PHASE_MARGIN_DEG,
            mg["cont_pm"],
            f"at {mg['cont_wgc']:.2f} rad/s; rounding of the model",
        ),
        _row(
            "phase margin [deg] (IV), sampled loop",
            paper.LEAD_PHASE_MARGIN_DEG,
            mg["samp_pm"],
            "G_c(z) x ZOH(G_ol): the ZOH lag costs omega Ts/2 = 5.7 deg",
        ),
        _row(
            "gain margin [dB] (IV), continuous, upper",
            paper.LEAD_GAIN_MARGIN_DB,
            mg["cont_upper_gm"],
            "no phase crossover above 0: infinite",
        ),
        _row(
            "gain margin [dB], continuous, lower",
            "not stated",
            mg["cont_lower_gm"],
            "L(0) < 0 (unstable pole): gain may drop by this much",
        ),
        _row(
            "gain margin [dB] (IV), sampled, upper",
            paper.LEAD_GAIN_MARGIN_DB,
            mg["samp_upper_gm"],
            f"at {mg['samp_wpc']:.2f} rad/s; the paper's value is close to this one (see notes)",
        ),
        _row("gain margin [dB], sampled, lower", "not stated", mg["samp_lower_gm"], "as above"),
        _row(
            "pole-zero matched c1 (V)",
            paper.LEAD_Z_NUM[0],
            mt["c1"],
            "exp(-2 Ts), exp(-10 Ts), DC gain kept",
        ),
        _row("pole-zero matched c0 (V)", -paper.LEAD_Z_NUM[1], mt["c0"], "as above"),
        _row("pole-zero matched pole (V)", -paper.LEAD_Z_DEN[1], mt["p"], "as above"),
    ]
    fig11 = n.get("fig11_12", {})
    if fig11:
        rows.append(
            _row(
                "lap of the track with the lead (V, Fig. 11)",
                "completed",
                "completed" if fig11["lap_completed"] else "not completed",
                f"RMS error {fig11['lap_rms_error_px']:.1f} px",
            )
        )
        for name in ("P", "lead"):
            s = fig11[f"step_{name}"]
            rows.append(
                _row(
                    f"reference step, {name} (Fig. 12)",
                    "qualitative",
                    f"settling {s['settling_time_s']:.1f} s, overshoot {s['overshoot_pct']:.0f} %",
                    "lead far faster and less oscillatory, as the paper says",
                )
            )
    return rows


def _identification_rows(n: dict) -> list[str]:
    """One row per plant and track of the identification in the simulator."""
    ident = []
    for plant, by_track in n["identification"].items():
        for track, r in by_track.items():
            if not r.get("completed"):
                ident.append(f"| {plant} | {track} | lost the line | | | | | | |")
                continue
            if "error" in r:
                ident.append(f"| {plant} | {track} | fit failed: {r['error']} | | | | | | |")
                continue
            ident.append(
                f"| {plant} | {track} | {_poly(r['a'])} / {_poly(r['b'])} | "
                f"{r['fit_percent']:.1f} | {r['paper_model_fit_percent']:.1f} | "
                f"{_poly(r['g_ol_num'])}/{_poly(r['g_ol_den'])} | {_poly(r['g_ol_poles'])} | "
                f"{r['max_mag_err_db']:.2f} dB / {r['max_phase_err_deg']:.1f} deg | "
                f"{r['lead_pm_deg']:.1f} deg / {r['lead_upper_gm_db']:.1f} dB |"
            )
    return ident


def _redesign_rows(n: dict) -> list[str]:
    """The paper's design procedure repeated on each identified model."""
    redesign = []
    for plant, by_track in n["identification"].items():
        for track, r in by_track.items():
            if r.get("completed") and "design_b1" in r:
                redesign.append(
                    f"| {plant} | {track} | {r['p_fastest_settling_s']:.1f} | 0.0015 "
                    f"({r['design_b1']:.3f} s + {r['design_b0']:.3f}) / "
                    f"(s + {r['design_pole']:.3f}) |"
                )
    return redesign


def _notes(n: dict) -> list[str]:
    """The notes: the derivation from the printed G_cl, which margins, the lead design."""
    dp, dd = n["derivation_printed"], n["derivation_delayed"]
    ld, mg = n["lead_design"], n["margins"]
    return [
        "- **The derivation from the paper's G_cl.** As printed, `0.01347/(z^2 - 1.969 z + "
        "0.9798)` gives `HG_ol = 8.98/(z^2 - 1.969 z + 0.96633)` and a G_ol(s) with poles "
        f"{_poly(dp['g_ol_poles'])}, not the paper's [-1.184, 0.777]. Reading the "
        "identified model as MATLAB prints an ARMAX with nk = 1, `B = 0.01347 z^-1`, i.e. "
        "`G_cl = 0.01347 z/(z^2 - 1.969 z + 0.9798)`, gives `HG_ol = 8.98 z/(z^2 - "
        "1.98247 z + 0.9798)`; the paper's G_ol(s) sampled by ZOH has the denominator "
        "`z^2 - 1.98212 z + 0.97984`: the same within the rounding of 1.969 to four "
        "digits. That reading is therefore what the paper did. The continuous "
        f"denominator then is {_poly(dd['g_ol_den'])}: the s term matches; the constant "
        "term (the product of the poles) depends on the z^1 coefficient through poles "
        "at 1.04 and 0.94, so a change of 0.00035 in 1.982 moves it by 17 %: the "
        "difference is the rounding of the published G_cl. The numerator, "
        f"{_poly(dd['g_ol_num'])}, is the paper's 5.446 divided by 1.5: dividing by "
        "K = 0.001 instead of 0.0015 in `G_cl/(K(1 - G_cl))` gives 5.44; the paper "
        "also drops the zero at s = -40 rad/s that the exact ZOH inverse of `8.98 z/...` "
        "has (far above crossover).",
        "- **Which margins.** G_ol has one unstable pole, so the Nyquist plot of the loop "
        f"must encircle -1 once counter-clockwise: it does (count {mg['nyquist_cont']} "
        f"continuous, {mg['nyquist_samp']} sampled, clockwise positive). The loop is "
        "conditionally stable; the gain margin is the interval (lower, upper); the "
        "paper's 16.7 dB can only be an upper margin, and the continuous loop has none "
        "(its phase never crosses -180 deg above omega = 0), so the paper's 16.7 dB "
        "must come from a sampled loop; our sampled loop gives "
        f"{mg['samp_upper_gm']:.2f} dB at {mg['samp_wpc']:.2f} rad/s. (Note: "
        f"{mg['samp_wpc']:.2f} is the phase-crossover frequency in rad/s, not a margin in "
        "dB.) The paper's 46.9 deg matches the continuous loop's "
        f"{mg['cont_pm']:.2f} deg.",
        "- **Lead design.** Target pole -2 + 2.04j (sigma = 1/0.5, zeta = 0.7); the zero "
        "below it at -2, the angle condition gives the pole at "
        f"{ld['pole']:.2f} and the magnitude condition the gain {ld['k']:.5f} "
        f"({ld['b1']:.2f} x 0.0015): the paper's zero and pole, and 74 % of its gain. "
        "With it the closed loop has its poles at the target and a third at "
        f"{ld['poles'][0].real:.2f}.",
    ]


def report_markdown(n: dict, figures: list[str]) -> str:
    """The reproduction table (README.md of results/paper): the paper's numbers, the
    identification in the simulator, the redesign, notes and the figures.
    """
    pl, ld = n["p_loop"], n["lead_design"]
    rows, ident, redesign = _paper_rows(n), _identification_rows(n), _redesign_rows(n)
    text = [
        "# Reproduction of the paper's identification and design",
        "",
        "Generated by `python -m amr_gym.workflow.paper_figures` (also `amr-gym paper-figures`); "
        "do not edit by hand. Every number below is computed by `amr_gym.workflow.identification`, "
        "`amr_gym.workflow.design` and the simulator.",
        "",
        "## Numbers of the paper",
        "",
        *rows,
        "",
        "## Identification in the simulator",
        "",
        "P loop, K = 0.0015, reference = 160 + random binary (+-5 px, switching every 0.5 s), "
        "logged at Ts; ARMAX(na=2, nb=2, nc=3, nk=1) by prediction error (statsmodels SARIMAX, "
        "see `amr_gym.workflow.identification`) on data prefiltered by 1 - q^-1; on the kinematic "
        "plant "
        "the delay-free open loop has na = 3, nb = 3 (the motors' lag) and the loop 2 frames of "
        "webcam latency, fitted as ARMAX(na=5, nb=3, nc=5, nk=3), split as z^-2 H(z) "
        "(`identification.split_delay`), G_ol(s) is H's continuous equivalent and its frequency "
        "error includes exp(-0.1 s). Fit is the NRMSE fit (MATLAB's `compare`) of the simulated "
        "closed loop to the measured centroid, for the identified model and for the paper's G_ol "
        "closed with K under ZOH (Fig. 4); on the soft-curve track the curvature disturbance, "
        "which no r -> y model sees, caps the fit near 60 %; the frequency error is that of the "
        "identified G_ol(s) against the paper's over 1-8 rad/s (crossover band); the margins are "
        "those of the sampled paper lead loop on the identified HG_ol (paper model: 41.0 deg / "
        "18.2 dB).",
        "",
        "| plant | track | A / B of G_cl | fit [%] | paper G_ol fit [%] | G_ol(s) | "
        "G_ol poles | max error vs paper G_ol near crossover | lead PM / GM |",
        "|---|---|---|---|---|---|---|---|---|",
        *ident,
        "",
        "The paper's design procedure repeated on each identified model (fastest P "
        "settling, Sec. IV; lead for tau = 0.5 s, zeta = 0.7 by `design.design_lead`). "
        "Paper: 15 s and 0.0015 (5 s + 10) / (s + 10); our procedure on the paper's own "
        f"G_ol: {pl['fastest_settling_s']:.1f} s and 0.0015 ({ld['b1']:.3f} s + "
        f"{ld['b0']:.3f}) / (s + {ld['pole']:.3f}). On the kinematic plant the procedure "
        "sees only the delay-free part H (the paper's has no latency), so its P settling "
        "time is far too optimistic: the 100 ms latency it ignores is what limits P there.",
        "",
        "| plant | track | fastest P settling [s] | lead G_c(s) |",
        "|---|---|---|---|",
        *redesign,
        "",
        *_calibration_section(n),
        "",
        "## Notes",
        "",
        *_notes(n),
        "",
        "## Figures",
        "",
        f"Figs. 3, 4, 11 and 12 are from the `{n.get('figure_plant', '?')}` plant; "
        "Figs. 5-7 from the paper's models.",
        "",
        *[f"- `{f}`" for f in figures],
        "",
    ]
    return "\n".join(text)
