# A control station's state estimate and residual, broadcast to the coupled stations
# (decentralized observer (5.2)/(5.11), shared residuals (5.12)). Topic: /cs{i}/state.
# One message carries every sample of the sub-system that the station keeps in the lifted
# buffer of the current unit (its Broadcast samples), in buffer order: sample n has
# sample_unit[n], previous_period[n], measured[n], the n-th block of x_hat (n_i values, the
# sub-system's state dimension) and the n-th block of residual (p_i values, its outputs).
std_msgs/Header header
uint64 slot         # TDMA slot of the unit's first slot; period k = slot / slots_per_period
uint32 subsystem    # sub-system index i (0-based) of the station
float64[] x_hat     # estimated deviations of the sub-system's states from the linearisation point, n_i per sample
float64[] residual  # y - C x_hat - F f_hat of the sub-system's outputs, p_i per sample (zeros where not measured)
uint32[] sample_unit    # per sample: the arithmetic unit j (0-based) at which it was taken
bool[] previous_period  # per sample: taken in the previous period (k - 1)
bool[] measured         # per sample: its residual has been formed (false = the residual block is not set)
