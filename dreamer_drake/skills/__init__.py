"""Skills (named task hierarchies) from YAML, and the skill state machine."""
