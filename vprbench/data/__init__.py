"""Traverses, images and their cache, datasets and pairing, resampling, precomputed inputs, model
weight files.
"""
