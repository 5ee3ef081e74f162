"""Mechanisms shared by the coarse-to-fine algorithms."""
