# Result of the preload optimiser: the redundant-leg force that keeps every actuator leg
# backlash-free, and the actuator-leg forces it predicts.

uint8 STATUS_OK=0
# demand beyond any backlash-free preload; the last feasible preload is held
uint8 STATUS_INFEASIBLE=1
uint8 STATUS_INVALID_INPUT=2

uint8 SOLVER_QP=0
uint8 SOLVER_CLOSED_FORM=1

std_msgs/Header header

uint8 status                  # one of STATUS_*
uint8 solver                  # one of SOLVER_*
float64 redundant_force       # N, desired
float64[6] actuator_force     # N, predicted
# N, smallest distance of an actuator-leg force to its backlash-free bound
float64 min_margin
int8 violated_leg             # -1 if none, else 0..5
float64 solve_time            # s
string message
