# A fault to set or clear at topic level, in slot time. Topic: /fault_injection/command;
# activations and deactivations are echoed on /fault_injection/events with the ground truth.
uint8 SET=0
uint8 CLEAR=1
uint8 ACTIVATED=2
uint8 DEACTIVATED=3
std_msgs/Header header
uint8 action
string name         # an identifier of the fault
string topic        # the proxied topic, e.g. /tank2/level
string channel      # the fault channel it realises, e.g. tank2.sensor
string kind         # bias | drift | stuck | scale | noise | loss_of_effectiveness | drop | drop_pattern | delay | duplicate | reorder
float64 magnitude   # SI units of the topic (or a probability, a factor, messages: by kind)
uint8[] pattern     # drop_pattern: 0/1 per TDMA unit
uint64 start_slot
uint64 end_slot     # exclusive; 0 = until cleared
uint64 slot         # for events: the slot of the activation or deactivation
