"""Launcher, recorder, scoring, run configurations and the quad command."""
