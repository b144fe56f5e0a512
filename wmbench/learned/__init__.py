"""Learned residual observers (SPEC sections 3 and 4): zoo, data, cells, training.

Importing this package imports nothing heavy; ``zoo`` (names, keys) and
``datasets``/``features`` (numpy) are torch-free, ``cells``/``model``/``train``/
``observer`` import torch. See docs/learned.md.
"""
