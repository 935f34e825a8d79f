# The TDMA master's beacon. Topic: /tdma/slot.
# realtime: one tick per period (the first slot's), horizon = min(slot + slots per period,
# end_slot); nodes keep the slots between ticks on their own clocks. lockstep: nodes may
# complete every slot below `horizon`; the tick is republished whenever the slowest node
# acknowledges progress.
std_msgs/Header header
uint64 slot         # realtime: the current slot; lockstep: the slowest node's progress
uint64 horizon      # nodes may complete every slot s < horizon
uint64 end_slot     # the run ends after this many slots (0 = unbounded)
