"""The foundation every other core package builds on: class and column names, the model
registry, paths, typed params, the command-line convention, progress, atomic files, geodesy,
numpy's dispatch, code digests, segmentation metrics, and the executors. It imports nothing
from the packages above it.
"""
