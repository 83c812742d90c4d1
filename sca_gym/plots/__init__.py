"""Figures (PNG)."""
