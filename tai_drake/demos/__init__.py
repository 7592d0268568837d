"""Demonstrations: the file format, the simulated human teacher and the automatic segmentation."""
