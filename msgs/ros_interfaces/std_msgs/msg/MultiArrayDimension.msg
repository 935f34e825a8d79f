# One dimension of a multi-array's layout.
string label
uint32 size
uint32 stride
