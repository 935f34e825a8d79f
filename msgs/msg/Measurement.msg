# Samples of one sub-system's sensors (or a coordinator's repacked samples), stamped with
# the TDMA slot in which they were taken. Topics: /tank{i}/level, /tank{i}/coupling,
# /pump{i}/flow, /coordinator{i}/measurements.
std_msgs/Header header
uint64 slot         # TDMA slot index; period k = slot / slots_per_period
uint32 subsystem    # sub-system index i (0-based); for a coordinator, the coordinator index
float64[] values    # the outputs in SI units (levels in m, flows in m^3/s)
bool[] valid        # one per value: false = lost or not delivered (an empty output, reading 6)
