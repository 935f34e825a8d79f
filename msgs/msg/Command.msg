# Control inputs computed in `slot`, in force from slot `apply_from_slot` on.
# Topics: /mcu/command (all inputs), /pump{i}/command (input u_i).
std_msgs/Header header
uint64 slot
uint64 apply_from_slot
uint32 subsystem    # 0-based index of the first input in `values`
float64[] values    # pump flows in m^3/s
