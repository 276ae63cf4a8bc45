"""Tutorial: identify -> design -> test, the paper's workflow in AMRTrack-v0.

Run it from the repository root::

    python tutorial/identify_design_test.py            # on the env's identified plant
    python tutorial/identify_design_test.py kinematic  # on another plant, if it exists

Read it top to bottom: each step prints what it found. The test suite runs this file
(``tests/test_tutorial.py``), so every claim it prints is checked on every commit.

The story (the paper, Secs. III-V):

1. The robot alone is unstable (a constant dV makes it drift off the line), so it is
   identified *in closed loop*: a proportional controller ``dV = K (reference - centroid)``
   with K = 0.0015 keeps it on a straight line while the reference jumps between two
   values at random (a binary excitation). We log reference and centroid every 0.05 s.
2. An ARMAX model of the closed loop ``G_cl(z)`` is fitted by the prediction-error
   method; the open loop follows from ``G_cl = K HG / (1 + K HG)``, and the continuous
   ``G_ol(s)`` from undoing the zero-order hold.
3. A lead compensator is designed on ``G_ol(s)`` for a time constant of 0.5 s and a
   damping of 0.7, checked with its margins, and discretised by pole-zero matching.
4. The controller is tested on the benchmark's tracks, next to the P controller and the
   paper's own lead.
"""

from __future__ import annotations

import sys

import control as ct
import numpy as np

from amr_gym import paper
from amr_gym.baselines.classical import LeadCompensator, PController, pole_zero_match
from amr_gym.bench import protocol, scoring
from amr_gym.bench.evaluation import evaluate
from amr_gym.workflow import design, identification


def step1_experiment(plant: str) -> identification.ExperimentData:
    """Step 1: the closed-loop experiment on a straight track."""
    data = identification.run_experiment(plant=plant, track="straight", seed=0)
    print(
        f"[1] experiment on {plant!r}: {data.r.size} samples ({data.t[-1]:.0f} s), "
        f"reference 160 +- {identification.PRBS_AMPLITUDE_PX:g} px, centroid between "
        f"{data.centroid_px.min():.0f} and {data.centroid_px.max():.0f} px"
    )
    assert data.completed, "the P loop lost the line during the experiment"
    return data


def step2_identify(data: identification.ExperimentData) -> identification.Identification:
    """Step 2: ARMAX closed loop, then the open loop, then continuous time."""
    ident = identification.identify(data)
    a, b = ident.armax.a, ident.armax.b
    print(
        f"[2] G_cl(z) = ({b[0]:.5f} z + {b[1]:.5f}) / (z^2 {a[1]:+.5f} z {a[2]:+.5f}); "
        f"simulation fit {ident.fit_percent:.1f} %"
    )
    num, den = identification.scaled(ident.g_ol, paper.G_OL_DEN[0])
    print(
        f"    G_ol(s) = {num[-1]:.4f} / ({den[0]:g} s^2 {den[1]:+.7f} s {den[2]:+.7f})"
        f"   (paper: 5.446 / (0.001 s^2 + 0.0004073 s - 0.0009205))"
    )
    poles = np.sort(ident.g_ol.poles().real)
    print(f"    open-loop poles {poles.round(3).tolist()}: one is unstable, as the paper says")
    assert poles[-1] > 0.0 > poles[0], "expected one stable and one unstable real pole"
    return ident


def step3_design(g_ol: ct.TransferFunction) -> tuple[LeadCompensator, dict]:
    """Step 3: P-loop limits, lead design, margins, pole-zero matching."""
    p_best = design.p_loop_settling(g_ol)
    print(
        f"[3] best P loop: 5 % settling {p_best.settling_time_s:.1f} s "
        f"(paper: {paper.P_SETTLING_TIME_S:g} s) -- too slow, hence a lead"
    )
    lead = design.design_lead(g_ol)
    gain, (b1, b0) = lead.paper_form()
    print(
        f"    lead for tau = {paper.LEAD_SPEC_TIME_CONSTANT_S} s, zeta = "
        f"{paper.LEAD_SPEC_DAMPING}: G_c(s) = {gain} ({b1:.3f} s + {b0:.3f}) / "
        f"(s + {lead.pole:.3f})   (paper: 0.0015 (5 s + 10) / (s + 10))"
    )
    poles = design.closed_loop_poles(lead.transfer_function(), g_ol)
    print(f"    closed-loop poles {np.round(poles, 3).tolist()}")
    assert np.min(np.abs(poles - lead.target)) < 1e-6, "the design missed its target pole"
    c1, c0, p = pole_zero_match((b1, b0), (1.0, lead.pole), paper.TS)
    controller = LeadCompensator(gain, c1, c0, p)
    g_cz = gain * ct.tf([c1, -c0], [1.0, -p], paper.TS)
    m = design.margins(g_cz * ct.c2d(g_ol, paper.TS, "zoh"))
    print(
        f"    G_c(z) = {gain} ({c1:.4f} z - {c0:.4f}) / (z - {p:.4f}); sampled loop: "
        f"PM {m.pm_deg:.1f} deg, GM {m.lower_gm_db:.1f} / {m.upper_gm_db:.1f} dB"
    )
    assert m.pm_deg > 30.0, "the sampled design has too little phase margin"
    return controller, {"lead": lead, "margins": m}


def step4_test(controller: LeadCompensator, plant: str) -> dict:
    """Step 4: the benchmark's evaluation, tiny protocol (2 held-out tracks)."""
    proto = protocol.tiny_protocol(plant)
    kwargs = {"tracks": proto.tracks, "seeds": proto.seeds, "env_kwargs": proto.env_kwargs}
    results = {}
    print(f"[4] evaluation on {', '.join(proto.tracks)} (plant {plant!r}, noise on)")
    for name, ctrl in (
        ("P", PController()),
        ("paper lead", LeadCompensator()),
        ("our lead", controller),
    ):
        agg = scoring.aggregate(evaluate(ctrl, name=name, **kwargs))
        results[name] = agg
        print(
            f"    {name:<11} completed {agg['completed']:.0%}, RMS error "
            f"{agg['rms_error_px']:.1f} px, RMS dV {agg['rms_dv']:.3f} V"
        )
    print(
        "    Our lead meets the specification on the model; whether it holds the tight "
        "curves of the competition road is what this step tells. Try a higher gain, or "
        "integral action (assignments/beat_lead)."
    )
    return results


def main(plant: str = "identified") -> dict:
    """The whole workflow; returns what each step produced."""
    data = step1_experiment(plant)
    ident = step2_identify(data)
    controller, designed = step3_design(ident.g_ol)
    results = step4_test(controller, plant)
    return {
        "data": data,
        "identification": ident,
        "controller": controller,
        **designed,
        "results": results,
    }


if __name__ == "__main__":
    main(*sys.argv[1:2])
