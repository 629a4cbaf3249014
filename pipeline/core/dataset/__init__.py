"""From labelled returns to training samples: derived inputs, the block split, oversampling,
windows and the paper's Algorithm 1, packed samples and their shards.
"""
