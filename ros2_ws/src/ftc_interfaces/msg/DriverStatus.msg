# Per-step status of the simulated joint driver (fara_sim_driver).
#
# The period of step k-1 is [t_{k-1}, t_k); this message is published with state k, at its end.
# late: the period was integrated WITHOUT the command answering state k-1 (it had not arrived
#   by tick k in realtime; in lockstep, a step the driver took on the wall clock with the brakes
#   on); the previous valid command was held (zero-order hold) instead.
# missed: a late period in which the watchdog had already counted `watchdog_cycles` or more
#   consecutive periods without a valid command, so the brakes were engaged for it. Every missed
#   period is also late; in lockstep every late period is missed (the driver waits instead of
#   holding, until the watchdog trips).
std_msgs/Header header          # stamp: t_k of the joint state published at this step
uint64 step                     # control step index k
string clock_mode               # realtime | lockstep
float64 period                  # s, wall time since the previous tick (realtime), 0 in lockstep
float64 command_latency         # s, wall time from publishing state k-1 (its latest copy) to the
                                # arrival of the command applied over [t_{k-1}, t_k); NaN if late
bool command_late               # the command answering state k-1 did not arrive in time (late)
int32 command_age               # periods between the state the applied command answers and
                                # state k-1: 0 in time, >= 1 late (an older answer or the held
                                # command), -1 before the first command
bool command_held               # no answer to any of the last max_command_age + 1 states had
                                # arrived: the previous command was held (command_age above the
                                # driver's admission window); a loop fault, like a missed period
uint64 late_cycles              # late periods so far (see above; the previous command was held)
uint64 missed_cycles            # missed periods so far (see above; brakes engaged by the watchdog)
uint64 rejected_commands        # invalid commands so far: wrong length, NaN/Inf, unknown joint
                                # names, stamp off the grid, stale (an earlier step, e.g. an answer
                                # that arrived after its tick) or from the future
uint64[] saturation_count       # per joint, periods with the command clipped to the torque limit
bool[] position_limit_hit       # per joint, latched: the joint reached a position limit and was
                                # stopped there (inelastic end stop) at some step of this run
bool brakes_engaged             # watchdog: no valid command for too long, the joints are held
bool started                    # the run has begun (a valid command answered step 0)
bool finished                   # the run reached the driver's `duration`; no more steps
