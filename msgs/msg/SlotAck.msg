# A node's progress report to the clock. Topic: /tdma/ack.
std_msgs/Header header
string node         # the node's name
uint64 completed    # the node has completed every slot below this (0 = ready to start)
