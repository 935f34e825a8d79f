# A node's progress report to the clock. Topic: /tdma/ack.
std_msgs/Header header
string node         # the node's name
string run_id       # the run the node belongs to (the clock counts only its own run's acks)
uint64 completed    # the node has completed every slot below this (0 = ready to start)
