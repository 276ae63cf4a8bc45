"""Every number of the paper, once, with the section it comes from.

Source: "Identification and Control of an Autonomous Mobile Robot" (the seed paper of
this project). Nothing else in the code base repeats these literals: import them.

Transfer functions are stored as coefficient tuples in descending powers, the
convention of python-control and scipy.signal.
"""

from __future__ import annotations

#: Sampling time of the camera and the controller, seconds (Sec. III-B).
TS: float = 0.05

#: Maximum motor voltage, volts (Sec. III-B).
V_MAX: float = 5.0

#: Fraction of V_MAX applied to both motors as the nominal voltage (Sec. III-B).
V_NOMINAL_FRACTION: float = 0.3

#: Nominal motor voltage, volts: ``V_right = V_NOMINAL + dV``, ``V_left = V_NOMINAL - dV``
#: (Sec. III-A, III-B).
V_NOMINAL: float = V_NOMINAL_FRACTION * V_MAX

#: Largest |dV| for which both ``V_NOMINAL + dV`` and ``V_NOMINAL - dV`` stay within
#: ``[-V_MAX, V_MAX]``, volts (derived).
DV_MAX: float = V_MAX - V_NOMINAL

#: Proportional gain used for the closed-loop identification and as the P baseline,
#: volts per pixel (Sec. III-B, IV).
K_P: float = 0.0015

#: Width of the camera image, pixels; the reference is its centre column (Fig. 11).
IMAGE_WIDTH_PX: int = 320

#: Reference for the horizontal position of the line's centroid, pixels (Fig. 11).
REFERENCE_PX: float = 160.0

#: Closed-loop model identified with K_P by ARMAX / prediction error (Sec. III-B):
#: ``G_cl(z) = 0.01347 / (z^2 - 1.969 z + 0.9798)``.
G_CL_NUM: tuple[float, ...] = (0.01347,)
G_CL_DEN: tuple[float, ...] = (1.0, -1.969, 0.9798)

#: Open-loop model from dV (volts) to centroid (pixels) derived from G_cl (Sec. III-B):
#: ``G_ol(s) = 5.446 / (0.001 s^2 + 0.0004073 s - 0.0009205)``.
G_OL_NUM: tuple[float, ...] = (5.446,)
G_OL_DEN: tuple[float, ...] = (0.001, 0.0004073, -0.0009205)

#: Lead compensator designed in continuous time (Sec. IV):
#: ``G_c(s) = 0.0015 (5 s + 10) / (s + 10)``.
LEAD_GAIN: float = K_P
LEAD_S_NUM: tuple[float, ...] = (5.0, 10.0)
LEAD_S_DEN: tuple[float, ...] = (1.0, 10.0)

#: The same compensator discretised by pole-zero matching (Sec. V):
#: ``G_c(z) = 0.0015 (4.135 z - 3.741) / (z - 0.6065)``.
LEAD_Z_NUM: tuple[float, ...] = (4.135, -3.741)
LEAD_Z_DEN: tuple[float, ...] = (1.0, -0.6065)

#: Design specifications of the lead compensator (Sec. IV).
LEAD_SPEC_TIME_CONSTANT_S: float = 0.5
LEAD_SPEC_DAMPING: float = 0.7

#: Stability margins of the lead loop stated in Sec. IV (Fig. 7).
LEAD_PHASE_MARGIN_DEG: float = 46.9
LEAD_GAIN_MARGIN_DB: float = 16.7

#: Fastest 5 % settling time achievable with a proportional gain, seconds (Sec. IV).
P_SETTLING_TIME_S: float = 15.0
