# A fault or warning raised by a node. A FAULT engages the safe hold (legs braked).

uint8 SEVERITY_WARN=1
uint8 SEVERITY_FAULT=2  # safe hold engaged

uint16 FAULT_STALE_COMMAND=1
uint16 FAULT_STALE_SENSOR=2
uint16 FAULT_LIMIT=3
uint16 FAULT_INVALID_INPUT=4
uint16 FAULT_NODE_LOST=5
uint16 FAULT_SOLVER=6
uint16 FAULT_SPECIMEN_FAILURE=7
uint16 FAULT_OPERATOR_ABORT=8  # an operator's ABORT (the console): leg_servo holds, the trial ends

std_msgs/Header header

uint8 severity  # one of SEVERITY_*
uint16 code     # one of FAULT_*
string source   # node name
string field    # offending field name, or empty
string message
