"""Scenarios: one YAML file = one runnable closed-loop diagram."""
