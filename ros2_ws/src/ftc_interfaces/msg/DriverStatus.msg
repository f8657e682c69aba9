# Per-step status of the simulated joint driver (fara_sim_driver).
std_msgs/Header header          # stamp: t_k of the joint state published at this step
uint64 step                     # control step index k
string clock_mode               # realtime | lockstep
float64 period                  # s, wall time since the previous tick (realtime), 0 in lockstep
float64 command_latency         # s, wall time from publishing state k-1 to its command's arrival
bool command_late               # the command answering state k-1 did not arrive in time
uint64 late_cycles              # cycles so far whose command was late (previous command held)
uint64 missed_cycles            # cycles so far with no valid command at all since the last one
uint64 rejected_commands        # invalid commands so far (length, NaN/Inf, stale stamp)
uint64[] saturation_count       # per joint, periods with the command clipped to the torque limit
bool[] position_limit_hit       # per joint, the joint reached a position limit and was stopped
bool brakes_engaged             # watchdog: no valid command for too long, the joints are held
