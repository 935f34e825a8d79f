# float64 values with their layout (an external plant's topic, read at one index).
MultiArrayLayout layout
float64[] data
