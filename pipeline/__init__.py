"""Airborne radar perception pipeline: recordings -> labelled dataset -> PointNet -> reports.

Reproduces Arroyo et al., "Segmentation of Drone Collision Hazards in Airborne RADAR
Point Clouds Using PointNet" (IEEE T-ITS 2024). Stage shells are the modules of this
package (one per DVC stage or tool); the library they share is pipeline.core.
"""

__version__ = "0.1.0"
