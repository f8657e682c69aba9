# One actuator fault (paper Eq. 4-6). docs/core_models.md defines each kind and profile.
# A profile's value is offset + amplitude * shape(t), gated by [start, start + duration).

string KIND_BIAS=bias
string KIND_LOSS_OF_EFFECTIVENESS=loss_of_effectiveness
string KIND_LOCK_IN_PLACE=lock_in_place
string KIND_TOTAL_FAILURE=total_failure

string PROFILE_CONSTANT=constant
string PROFILE_STEP=step
string PROFILE_RAMP=ramp
string PROFILE_SINE=sine

uint32 id            # assigned by the injector; 0 in a request
string joint         # joint name, e.g. joint_2, or its 1-based number as text, e.g. 2
string kind          # one of KIND_*
string profile       # one of PROFILE_*; empty for lock_in_place and total_failure
float64 amplitude    # N m for bias, dimensionless (rho) for loss_of_effectiveness
float64 offset       # same unit as amplitude
float64 frequency    # Hz (sine)
float64 phase        # rad (sine)
float64 rise_time    # s (step, ramp)
float64 start        # s of graph time at which the fault window opens
float64 duration     # s; 0 or .inf keeps the fault until it is cleared
