"""Physical constants and numerical settings shared by the solver (SI units)."""
import math

from . import jitcache

R0_EARTH_M = 6378137.0          # m, equatorial radius (paper: 6378.137 km)
G0_M_S2 = 9.80665               # m/s^2, standard gravity
OMEGA_EARTH_RAD_S = 7.292115e-5  # rad/s, Earth rotation rate (only sets V0)
DEG = math.pi / 180.0           # rad per degree

# U.S. Standard Atmosphere 1976 constants
R_AIR_J_KG_K = 287.05287        # J/(kg K), specific gas constant of air
GAMMA_AIR = 1.4                 # ratio of specific heats
P_SEA_LEVEL_PA = 101325.0       # Pa
T_SEA_LEVEL_K = 288.15          # K
R_EARTH_GEOPOT_M = 6356766.0    # m, radius used for geopotential altitude in US 1976
US1976_LAYERS_TOP_M = 86000.0   # m geometric (84.852 km geopotential), the top of its seven closed-form layers

# One Numba policy for every kernel: cached, released GIL, no fastmath.
jitcache.install()   # before any kernel is defined: the solver's kernels cache in a folder keyed by its source
NUMBA_OPTS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
PAR_OPTS = dict(NUMBA_OPTS, parallel=True)   # the per-layer prange kernels

# Limits shared by the network, the re-simulation and the baselines (one definition each).
DEFAULT_SPEED_TOLERANCE = 0.005          # -, |V - V_f| / V_f at the target: the propellant margin's definition
DEFAULT_GAMMA_TOLERANCE_RAD = 0.5 * DEG  # rad, |gamma - gamma_f| at the target
TARGET_ALTITUDE_TOLERANCE_M = 1000.0     # m, a re-flight counts as at the target altitude within this
STALL_SPEED_M_S = 1.0                    # m/s, below this a flight has stalled (every integrator stops)
IMPACT_ALTITUDE_M = -1.0                 # m, below this the vehicle has hit the ground
MAX_ARC_STEPS = 4000                     # RK4 steps one network arc may take before it is dropped
