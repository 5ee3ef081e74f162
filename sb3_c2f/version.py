"""The package version, stamped into saved models, replay buffers and results files."""

#: The version of sb3-c2f (files written by another version are refused with the fix).
__version__ = "0.1.0"
