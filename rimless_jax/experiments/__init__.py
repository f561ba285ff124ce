"""Experiments: the scripts that regenerate the seeds' figures and tables.

Each module exposes ``run(out_dir, quick) -> dict``: it writes its figures (PNG) and data
(JSON) into ``out_dir`` atomically and returns its key numbers (JSON-able). The scripts in
the repository's ``experiments/`` folder and ``rimless-jax reproduce`` are thin callers of
these functions; nothing here is a second library.
"""
