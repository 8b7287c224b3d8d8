# State of the joint load controller, per degree of freedom at the specimen centre of rotation.
# header.frame_id = specimen_cor
# DOF order: [x, y, z, rx, ry, rz]

uint8 MODE_POSITION=0
uint8 MODE_LOAD=1
uint8 MODE_UNCONSTRAINED=2

std_msgs/Header header

uint8[6] mode                  # one of MODE_* per DOF
float64[6] target              # N or N*m in LOAD/UNCONSTRAINED, m or rad in POSITION
float64[6] measured            # same units as target
float64[6] error               # target - measured, same units as target
float64[6] gain                # (m/s)/N or (rad/s)/(N*m)
float64[6] velocity_command    # m/s or rad/s
geometry_msgs/Wrench wrench_cor  # N, N*m, at specimen_cor
bool active
