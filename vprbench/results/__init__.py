"""What a run produces: the evaluator, retrievals and exports, the run record, result schemas,
provenance, reading a result back.
"""
