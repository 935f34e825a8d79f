# The supervisor's verdict on one fault channel, published when it changes
# (TransientLocal: late joiners get the latest). Topic: /supervisor/alarm.
uint8 CLEARED=0
uint8 RAISED=1
std_msgs/Header header
uint64 slot
string source       # the estimator node whose estimate raised or cleared it
string channel
uint8 state         # CLEARED or RAISED
float64 estimate    # the estimate at the transition
float64 threshold
float64 persistence_s  # how long the estimate had to stay beyond the threshold
