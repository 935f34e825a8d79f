# How a multi-array's data is laid out: its dimensions and the padding before the data.
MultiArrayDimension[] dim
uint32 data_offset
