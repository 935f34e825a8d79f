# One float64 value (an external plant's sensor or actuator topic, wncs launch `plant: external`).
float64 data
