"""The controller system: the skill state machine, the estimator and the whole-body
controller in one Diagram, with the same ports against the simulated robot and the
hardware interface."""
