"""How well the models do: the evaluate stage's scoring and tables, unseen-flight
generalisation, sensor characterisation, cross-validation and sweeps.
"""
