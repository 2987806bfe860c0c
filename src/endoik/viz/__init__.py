"""Figures, animations and the HTML view of a motion."""
