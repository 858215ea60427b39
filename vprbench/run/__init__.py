"""Running methods: the runner, robustness sweeps over resampling conditions, writing a run folder, the
conformance helpers.
"""
