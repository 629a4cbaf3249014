"""From labelled returns to tracked hazards: detections per window, the obstacle
map, the multi-target tracker, closest approach and alerts, and the object-level metrics."""
