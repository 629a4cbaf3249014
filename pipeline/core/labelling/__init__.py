"""From ingested returns to labels: time synchronisation, the GPS gate (the paper's inequality
(1)), GPS and region labelling, merging, and the label reports.
"""
