"""Airborne radar perception pipeline: recordings -> labelled dataset -> PointNet -> reports.

Reproduces Arroyo et al., "Segmentation of Drone Collision Hazards in Airborne RADAR
Point Clouds Using PointNet" (IEEE T-ITS 2024). One module per DVC stage.
"""

__version__ = "0.1.0"
