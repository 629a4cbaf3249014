"""What goes back out as recordings: Foxglove MCAP writing, labelled PointCloud2 topics, the
review MCAP and follow mode.
"""
