# The three-tank with the pump faults of Section 6.3.3 instead of sensor faults.
# `entry: level_rate` enters the fault as a level rate (E_f,i = 1), which discretises to
# the thesis's E_d,fi = B_d,di of (6.11); `entry: flow` enters it in m^3/s through B_i.
plant:
  kind: three_tank
  faults:
    actuator: {entry: level_rate}
