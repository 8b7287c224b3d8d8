# Setpoints for the six actuator legs and the redundant (preload) leg.
# Leg order is the rig file's leg order (0..5).

uint8 MODE_HOLD=0      # brake and hold the current length; setpoints ignored
uint8 MODE_POSITION=1  # length, moving on at velocity until the next command (PVT)
uint8 MODE_VELOCITY=2
uint8 MODE_FORCE=3

std_msgs/Header header

uint8 mode                  # one of MODE_*, for the six actuator legs
float64[6] length           # m
float64[6] velocity         # m/s
float64[6] force            # N, feed-forward

uint8 redundant_mode        # one of MODE_*
float64 redundant_length    # m
float64 redundant_velocity  # m/s
float64 redundant_force     # N

uint32 sequence             # sequence of the LegStates message this command answers
