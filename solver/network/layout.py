"""Column indices of a label's state vector, and of the solver's counters. Shared by every mode."""

S_T = 0          # s, arrival time
S_V = 1          # m/s
S_GAMMA = 2      # rad
S_M = 3          # kg
S_R = 4          # m, radius
S_BETA = 5       # rad, range angle
S_ALPHA = 6      # rad, the control on the arc that reached this label
S_ALPHA_TRIM = 7  # rad, paper: the trim alpha the arc's geometry demands; dynamic: the alpha flown at its start
S_QALPHA = 8     # Pa rad, largest |q alpha| on the arc
S_LIFT = 9       # N, paper mode: the lift the arc demands (else lift at the label)
S_DRAG = 10      # N, drag used on the arc
S_CTRL = 11      # index of the control (dynamic) or source node (paper) on the arc
S_THETA = 12     # rad, dynamic: the pitch attitude gamma + alpha at the label (continuous from arc to arc)
NS = 13
# The rotating-Earth dynamic mode (modes/rotating.py) keeps its 3-DOF state in these shared columns, which
# the planar dynamic mode leaves at 0: no column is added (the paper mode's labels are m x n x NS).
S_XTRACK = S_LIFT    # rad, rotating: the position's angle out of the launch plane (towards its normal)
S_HEADING = S_DRAG   # rad, rotating: the inertial velocity's horizontal angle off the plane's along-track direction

STATE_NAMES = ("t", "V", "gamma", "m", "r", "beta", "alpha", "alpha_trim", "q_alpha_arc", "lift_arc", "drag_arc",
               "control", "theta")

# Counters (arcs), summed over layers.
C_EVALUATED = 0
C_FEASIBLE = 1
C_PRUNED_QALPHA = 2    # paper: the arc's q*alpha; dynamic: the flown alpha left the alpha or q*alpha limit
C_PRUNED_STALL = 3     # V <= 0 at the arc's end
C_PRUNED_TRIM = 4      # enforce_trim: |alpha_trim| > alpha_max
C_PRUNED_CLIMB = 5     # dynamic: the arc cannot reach the next layer (descends or V collapses)
C_PRUNED_BIN = 6       # dynamic: lost to a better label in its bin
C_DUPLICATE = 7        # dynamic: not flown, same flight as a less extreme saturated control
C_PRUNED_DV = 8        # dynamic: even the ideal rocket equation cannot reach V_f from this label
NC = 9
COUNTER_NAMES = ("evaluated", "feasible", "pruned_q_alpha", "pruned_stall", "pruned_trim", "pruned_climb",
                 "pruned_bin", "duplicate", "pruned_delta_v")
