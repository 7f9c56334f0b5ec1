"""Labelled dataset generation (paper Sec. IV-A): situations from a dataset config, a label for sampled unordered
grasp pairs from the planner (re-checked) and the twin (clean replay), one atomic shard per situation, a seeded
split by situation, a dataset card and a label audit. Parallel through Dask; torch-free."""
