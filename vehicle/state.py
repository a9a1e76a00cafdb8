"""Index names of the 12-state vector and of the actuator vector (chapter's order, eq. 30).

State ``x = [u v w | p q r | x y z | phi theta psi]``: body-fixed linear (m/s) and angular (rad/s)
velocities, NED position (m, z positive down), Tait-Bryan zyx Euler angles (rad).
Inputs ``u = [delta_r, delta_s, n, (delta_bp, delta_bs)]``: stern rudder (rad), stern planes (rad),
propeller rate (rad/s), optional bow planes (rad, default 0).
"""
U, V, W, P, Q, R, X, Y, Z, PHI, THETA, PSI = range(12)
N_STATES = 12
STATE_NAMES = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
ANGLE_STATES = (PHI, THETA, PSI)

DELTA_R, DELTA_S, PROP_N, DELTA_BP, DELTA_BS = range(5)
N_INPUTS = 3
INPUT_NAMES = ("delta_r", "delta_s", "n", "delta_bp", "delta_bs")
