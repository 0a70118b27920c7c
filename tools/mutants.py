"""One-line mutants of pumasim for tools/mutate.py: (name, file, old text, new text[, n]).

``old`` must occur in ``file``; the n-th occurrence (default the first and only one: the script
refuses an ambiguous ``old`` without n) is replaced by ``new``. Each mutant changes behaviour a
user can see; the suite must kill every one. Names say what the mutant breaks.
"""

SK = "src/pumasim/_simkernels.py"
KN = "src/pumasim/_kernels.py"
SIM = "src/pumasim/sim.py"
MOD = "src/pumasim/model.py"
REC = "src/pumasim/recording.py"
TRJ = "src/pumasim/trajectory.py"
TOML = "src/pumasim/data/puma560.toml"
GAINS = "src/pumasim/data/gains.json"

MUTANTS = [
    # --- control laws (issue 16's list first) -------------------------------------------
    ("law: ddqd feed-forward removed", SK, "u[j] += ddqd[j]", "u[j] += 0.0"),
    ("law: jmove/jtrack decoupled without A", SK, "s += A[i, j] * u[j]",
     "s += (i == j) * u[j]"),
    ("law: op-space decoupling without mu", SK, "s = mu[i] + pp[i]", "s = pp[i]"),
    ("law: track without ddxd", SK, "F[i] += ddxd[i]", "F[i] += 0.0"),
    ("law: njhold with an extra +G", SK,
     "        else:\n            for j in range(n):\n                tau[j] = u[j]\n        return",
     "        else:\n            for j in range(n):\n                tau[j] = u[j] + G[j]\n        return"),
    ("law: op-space saturation removed", SK, "_saturate(vs, kpos, lim[0], lim[1])", "pass"),
    ("law: njgoto dqmax clip removed", SK, "v = min(max(v, -dqmax[j]), dqmax[j])", "v = v"),
    ("law: goto's dx* with half the kp/kv pull", SK,
     "vs[i] = dxd[i] - kp[i] / max(kv[i], 1e-4) * e[i]",
     "vs[i] = dxd[i] - 0.5 * kp[i] / max(kv[i], 1e-4) * e[i]"),
    ("law: proj1 does not float after its spline", SK, "if after_end and law[7] != 0:",
     "if False and law[7] != 0:"),
    ("law: the table's decoupling ignored", SK, "law[1] != 0, law[2] != 0, law[3] != 0",
     "False, law[2] != 0, law[3] != 0"),
    ("law: line goal is not the nearest line point", SK, "            xl[i] = v\n",
     "            xl[i] = xd[i]\n"),
    ("law: gravity compensation sign", SK,
     "rnea(K, S6, Iw, zero, zero, 1.0, G, vel, acc, f)",
     "rnea(K, S6, Iw, zero, zero, -1.0, G, vel, acc, f)"),
    ("law: quaternion error sign (one axis)", SK,
     "e[k] = -2.0 * (-qx * d0 + qw * d1 - qz * d2 + qy * d3)",
     "e[k] = 2.0 * (-qx * d0 + qw * d1 - qz * d2 + qy * d3)"),
    ("law: mu with +Lambda dJ dq", KN, "mu[i] = sb - sj", "mu[i] = sb + sj"),
    ("law: singularity damping threshold sbound instead of sbound^2", KN,
     "thr = damping * damping", "thr = damping"),
    # --- fields and limits ----------------------------------------------------------------
    ("field: obstacle potential attracts", SK, "F[i] += mag * (", "F[i] -= mag * ("),
    ("field: obstacle range 2 rho0", SK, "if rho < rho0:", "if rho < 2 * rho0:"),
    ("field: joint-limit potential sign", SK, "            tau[j] += push\n",
     "            tau[j] -= push\n"),
    ("field: joint-limit potential unbounded", SK,
     "push = cap if rho <= 0.0 else min(kj * (1.0 / rho - 1.0 / q0) / (rho * rho), cap)",
     "push = kj * (1.0 / max(rho, 1e-5) - 1.0 / q0) / (max(rho, 1e-5) ** 2)", 1),
    ("field: joint-limit potential q0 default", SIM, "self.jl_q0, self.jl_kj = 0.1, 0.01",
     "self.jl_q0, self.jl_kj = 0.2, 0.01"),
    ("field: drag spring pulls the wrong way (x)", SK,
     "f0, f1, f2 = k * (spring[4] - p0)", "f0, f1, f2 = k * (p0 - spring[4])"),
    ("limit: torque limit 10% loose", SK,
     "tau[j] = min(max(tau[j], -taumax[j]), taumax[j])",
     "tau[j] = min(max(tau[j], -taumax[j]), 1.1 * taumax[j])"),
    # --- physics ----------------------------------------------------------------------------
    ("physics: joint stops disabled", SK, "            if stops:\n",
     "            if False:\n"),
    ("physics: zero-crossing stop of stiction removed", SK,
     "dq[j] = 0.0          # zero crossing", "pass"),
    ("physics: substeps ignored", SK, "h_ = dt / nsub", "h_ = dt; nsub = 1"),
    ("physics: RK4 stage 4 weight", SK,
     "q[j] += h_ / 6.0 * (kq[0, j] + 2 * kq[1, j] + 2 * kq[2, j] + kq[3, j])",
     "q[j] += h_ / 6.0 * (kq[0, j] + 2 * kq[1, j] + 1 * kq[2, j] + 2 * kq[3, j])"),
    ("physics: RK4 stage offsets all h/2", SK, "c = h_ if st == 3 else 0.5 * h_",
     "c = 0.5 * h_"),
    ("physics: viscous friction sign", SK, "f = -visc[j] * dq[j]", "f = visc[j] * dq[j]"),
    ("physics: Coulomb friction sign (dq > 0)", SK,
     "            elif dq[j] > 0.0:\n                f -= coul[j]\n",
     "            elif dq[j] > 0.0:\n                f += coul[j]\n"),
    ("physics: static friction threshold doubled", SK, "ratio = abs(need) / fs[j]",
     "ratio = abs(need) / (2 * fs[j])"),
    ("physics: stick speed 1e-2", SK, "V_STICK = 1e-3", "V_STICK = 1e-2"),
    # --- the course -------------------------------------------------------------------------
    ("course: circle clockwise", SIM, '"ccw", prof', '"cw", prof'),
    ("course: circle rate 2 pi / 4", SIM, '"rate": 2 * math.pi / 5', '"rate": 2 * math.pi / 4'),
    ("course: circle centre y 0.30", SIM, '"centre": (0.6, 0.35)', '"centre": (0.6, 0.30)'),
    ("course: proj3 amax 2 pi / 20", SIM, '"amax_proj3": 2 * math.pi / 25',
     '"amax_proj3": 2 * math.pi / 20'),
    ("course: proj2 kp", GAINS, '"proj2": {"kp": [5000.0, 4500.0, 180.0]',
     '"proj2": {"kp": [5000.0, 4000.0, 180.0]', 1),
    ("course: default gains kp 300", GAINS, '"default": {"kp": 400.0', '"default": {"kp": 300.0'),
    # --- plans ------------------------------------------------------------------------------
    ("plan: njtrack duration 1.0 D / dqmax", TRJ, "T = np.maximum(1.5 * D / vm, np.sqrt(6 * D / am))",
     "T = np.maximum(1.0 * D / vm, np.sqrt(6 * D / am))"),
    ("plan: njtrack from the sim's dqmax ignored", SIM,
     "T = min_duration(q0, qd, self.dq_max, self.ddq_max)",
     "T = min_duration(q0, qd, self.robot.dq_max * 2, self.ddq_max)"),
    ("plan: goto goal not clamped to the limits", SIM,
     "q=np.clip(goal, self.q_min, self.q_max)", "q=goal"),
    ("plan: xtrack takes the first IK branch", SIM,
     "qd = sols[np.argmin(np.abs(np.angle(np.exp(1j * (sols - q0)))).sum(1))]", "qd = sols[0]"),
    ("plan: op-space track twice dxmax", SIM, "lin = np.r_[np.full(k, dxmax), ",
     "lin = np.r_[np.full(k, 2 * dxmax), "),
    # --- the model --------------------------------------------------------------------------
    ("model: every inertia scaled by 1.2", MOD, "inertia=np.array([b[2] for b in merged])",
     "inertia=1.2 * np.array([b[2] for b in merged])"),
    ("model: parallel-axis sign flipped when merging", MOD,
     "I += Ib + mb * (r @ r * np.eye(3) - np.outer(r, r))",
     "I += Ib - mb * (r @ r * np.eye(3) - np.outer(r, r))"),
    ("model: motor inertia dropped", MOD, 'armature=arr("motor_inertia")',
     'armature=0 * arr("motor_inertia")'),
    ("model: gravity 9.80", TOML, "gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -9.80]"),
    ("model: joint 5 torque limit 21.1", TOML, "tau_max = 20.1", "tau_max = 21.1"),
    ("model: joint 2 static friction 4.0", TOML, "static = 5.0", "static = 4.0", 2),
    ("model: link 3 inertia correction undone", TOML, "inertia = [0.1966, 0.0154, 0.212]",
     "inertia = [0.2, 0.0154, 0.212]"),
    ("model: tool tip 0.09", TOML, "tip = [0.0, 0.0, 0.1]", "tip = [0.0, 0.0, 0.09]"),
    # --- recording --------------------------------------------------------------------------
    ("record: qd and tau columns swapped (gather save)", REC,
     "self.t[:, None], self.q, self.dq, self.qd, self.tau,",
     "self.t[:, None], self.q, self.dq, self.tau, self.qd,"),
    ("record: qd and tau swapped (gather load)", REC, "qd=c[2], tau=c[3]", "qd=c[3], tau=c[2]"),
    ("record: CSV column order", REC, 'for a in ("q", "dq", "tau", "qd"):',
     'for a in ("q", "dq", "qd", "tau"):'),
    ("record: CSV precision 4 digits", REC, 'fmt="%.10g"', 'fmt="%.4g"'),
    ("record: x column is the setpoint", SK, "R_x[rec, i] = x[i]", "R_x[rec, i] = SPx[k, i]"),
    ("record: time of the next tick", SK, "R_t[rec] = t\n", "R_t[rec] = t + dt\n"),
    ("record: dx doubled", SK, "        dxout[i] = s\n", "        dxout[i] = 2 * s\n"),
    # --- trajectories -----------------------------------------------------------------------
]
