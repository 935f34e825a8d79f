# One estimator step. Topics: /fe/mcu/estimate (centralized), /fe/cs{i}/estimate.
std_msgs/Header header
uint64 slot
string source       # the node that estimates (e.g. mcu, cs1)
string estimator    # krein | krein_augmented | observer
string[] channels   # fault channels, e.g. tank1.sensor
float64[] estimate  # fault estimate per channel in physical units (m or m^3/s)
bool[] fresh        # per channel: estimated in this step (false = last value held)
float64 gamma       # the gamma the step used
bool conditions_ok  # the existence conditions (4.26) held at this step
