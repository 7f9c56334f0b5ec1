"""Grasp-pair ranking with the CE model: model inputs (shared with training), affinities, the ONNX ranker."""
