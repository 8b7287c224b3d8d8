# Measured state of the rig's legs: the six actuator legs, the six passive sensing legs and
# the redundant (preload) leg. Leg order is the rig file's leg order (0..5).

uint8 STATUS_OK=0
uint8 STATUS_HOLDING=1  # brakes on
uint8 STATUS_FAULT=2

std_msgs/Header header

float64[6] actuator_length    # m
float64[6] actuator_velocity  # m/s
float64[6] actuator_force     # N, axial, + = leg pushes the platform away from the base

float64[6] sensing_length     # m
float64[6] sensing_velocity   # m/s

float64 redundant_length      # m
float64 redundant_velocity    # m/s
float64 redundant_force       # N, from the redundant leg's load cell

uint8 status                  # one of STATUS_*
uint32 sequence               # incremented by one per message
