# A pressure reading (Pa) and its variance (0: unknown).
std_msgs/Header header
float64 fluid_pressure
float64 variance
