"""The campaign as it comes: campaign.yaml, radar MCAPs and their driver layouts, flight logs,
hand-made label files and boxes, the recording list, the input checks, the doctor and ingest.
"""
