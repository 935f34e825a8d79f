# A control station's state estimate and residual, broadcast to the coupled stations
# (decentralized observer with shared residuals, (5.11)). Topic: /cs{i}/state.
std_msgs/Header header
uint64 slot
uint32 subsystem
float64[] x_hat     # estimated deviations of the sub-system's states from the linearisation point
float64[] residual  # y - C x_hat of the sub-system's delivered outputs
