"""Offline analyses on the control model: static optimal poses, limits."""
