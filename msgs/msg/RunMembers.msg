# The run's identity and its members, published once by the clock when every node has reported
# ready. The suite's nodes accept samples on the suite's topics only from writers of these DDS
# participants (DESIGN.md section 3). Topic: /tdma/run (Reliable, TransientLocal).
std_msgs/Header header
string run_id          # the run (the launcher's, or the launch file's `run_id`)
string[] nodes         # the run's nodes, the clock first
string[] participants  # each node's DDS participant: its GUID prefix, 24 hex digits
