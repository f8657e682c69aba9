# Internal state of the sliding mode controller for one control step (paper Eq. 18-25, 46-48).
std_msgs/Header header          # stamp: time of the joint state the command answers
uint64 step                     # control step index k
string[] joint_names
string law                      # pftc_smc | aftc_smc | aftc_ssmc
string trajectory               # the desired trajectory's preset (ftc_core.trajectories):
                                # q_d, dq_d of the steps between two states (state_period)
bool estimate_used              # false while the controller runs without compensation
float64[] desired_position      # q_d(t_k) of the trajectory, rad (the desired state of step k)
float64[] desired_velocity      # dq_d(t_k), rad/s
float64[] error                 # e = q_d - q, rad
float64[] error_rate            # de/dt, rad/s
float64[] sync_error            # synchronisation error epsilon (Eq. 18), rad
float64[] cross_coupling_error  # xi (Eq. 20), rad
float64[] xi_integral           # integral of xi kept by the law, rad s
float64[] sliding_surface       # s (Eq. 24 or 47), rad/s
float64[] torque                # commanded torque tau, N m
float64[] torque_compensation   # tau_ob = -M(q) phi_hat, N m
bool reconfiguration            # the controller acts on a classified stuck or failed joint
bool[] excluded                 # per joint: taken out of the law (reconfigured)
float64[] reconfiguration_time  # s of graph time each joint was taken out, NaN if not
string[] reconfiguration_reason # per joint: the class it was taken out for (stuck |
                                # total_failure), '' if not
string[] joint_policy           # per joint: law | hold | own (the command of an excluded joint)
