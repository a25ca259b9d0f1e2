"""The paper's state and input vectors (Eq. 7-8): names, order and units, in one place.

All states and inputs are *deviations from the trim point*. The units are the ones the
agents and the paper's tables use, so that no conversion happens in the training loop:

==========  =====  ===========================================
state       unit   meaning
==========  =====  ===========================================
h           m      altitude
theta       deg    pitch angle
V           m/s    true airspeed
alpha       deg    angle of attack
q           deg/s  pitch rate
gamma       deg    flight-path angle (= theta - alpha)
gamma_dot   deg/s  flight-path angular rate (= q - alpha_dot)
T           lbf    engine thrust (first-order lag of the set-point)
delta_e     deg    elevator position (actuator output)
==========  =====  ===========================================

Inputs ``u = [T_cmd, delta_e_cmd]``: thrust set-point in lbf, elevator command in deg.
"""

from __future__ import annotations

STATE_NAMES: tuple[str, ...] = ("h", "theta", "V", "alpha", "q", "gamma", "gamma_dot", "T", "delta_e")
STATE_UNITS: tuple[str, ...] = ("m", "deg", "m/s", "deg", "deg/s", "deg", "deg/s", "lbf", "deg")
INPUT_NAMES: tuple[str, ...] = ("T_cmd", "delta_e_cmd")
INPUT_UNITS: tuple[str, ...] = ("lbf", "deg")

# indices, so that code reads x[Q] rather than x[4]
H, THETA, V, ALPHA, Q, GAMMA, GAMMA_DOT, T, DELTA_E = range(9)
T_CMD, DELTA_E_CMD = range(2)

#: unit of every signal name (states, inputs): signal names stay plain ("q", "delta_e_cmd"),
#: their units live here (python-control systems of f16rl.model.forms use these names)
UNITS: dict[str, str] = dict(zip(STATE_NAMES + INPUT_NAMES, STATE_UNITS + INPUT_UNITS))

N_STATES = len(STATE_NAMES)
N_INPUTS = len(INPUT_NAMES)

FT_TO_M = 0.3048
LBF_TO_N = 4.4482216152605
G0_MPS2 = 9.80665

#: the paper's velocity-hold law (section IV.A): T = -300 lbf per ft/s of speed error
VELOCITY_HOLD_GAIN_LBF_PER_FTPS = 300.0
#: the same gain in this module's units (V in m/s)
VELOCITY_HOLD_GAIN_LBF_PER_MPS = VELOCITY_HOLD_GAIN_LBF_PER_FTPS / FT_TO_M

#: simulation step (100 Hz, as in the paper)
DT_S = 0.01
