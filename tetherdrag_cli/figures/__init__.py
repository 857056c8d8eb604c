"""Figures of the studies (matplotlib, imported on use)."""
