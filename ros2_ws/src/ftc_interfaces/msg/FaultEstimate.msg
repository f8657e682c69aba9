# Output of the extended state observer for one control step (paper Eq. 10 and 54).
std_msgs/Header header          # stamp: time of the joint state this estimate belongs to
uint64 step                     # control step index k of that joint state
string[] joint_names
float64[] phi_hat               # raw ESO estimate of phi, rad/s^2 (Eq. 10)
float64[] phi_hat_filtered      # after the low-pass filter of Eq. 54, rad/s^2
float64[] torque_estimate       # -M(q) phi_hat_filtered, N m: the estimate of zeta (Eq. 8)
float64[] threshold_lower       # detection band on torque_estimate, N m
float64[] threshold_upper       # N m
bool[] detected                 # per-joint detection flags, latched
float64[] detection_time        # s of graph time, NaN while not detected
int32 isolated_joint            # 0-based index of the first joint detected, -1 if none
bool detection_suspended        # a loop fault, not an actuator fault: the period was not observed
                                # (braked, or its state never arrived) or is within the settle
                                # time after one; detection is suspended (docs/core_models.md)
string[] fault_class             # per joint: none | additive | multiplicative | stuck |
                                 # total_failure (ftc_core.classification, docs/core_models.md)
float64[] classification_time    # s of graph time of each joint's decision, NaN while none
float64[] classification_margin  # margin of the deciding test at the decision, NaN while none
