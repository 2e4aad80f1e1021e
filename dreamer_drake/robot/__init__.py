"""Robot interfaces with identical ports: the simulated robot (and, in
dreamer_drake.hardware, the LCM hardware interface)."""
