# A step in a trial's life: start and end of the trial, its phases and cycles.

uint8 EVENT_TRIAL_START=0
uint8 EVENT_PHASE_START=1
uint8 EVENT_CYCLE_START=2
uint8 EVENT_PHASE_END=3
uint8 EVENT_TRIAL_END=4
uint8 EVENT_ABORT=5
uint8 EVENT_INFO=6

std_msgs/Header header

uint8 event       # one of EVENT_*
string trial_id
string phase
uint32 cycle
string message
