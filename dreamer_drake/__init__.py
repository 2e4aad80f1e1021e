"""dreamer_drake: prioritized whole-body compliant control of the Dreamer humanoid on Drake."""

__version__ = "0.1.0"
