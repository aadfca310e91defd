"""Scale-out: chunked batches on the local process or on Ray (maps, evaluations, robustness, tuning).

:mod:`maglev_env.scale.backend` holds the backend abstraction (chunking, retry, resume); the jobs built on it
live with what they compute (:func:`maglev_env.diagnostics.sweeps.analyse_grid`,
:func:`maglev_env.scale.episodes.evaluate_chunked`).
"""

from maglev_env.scale.backend import (
    BACKENDS,
    Backend,
    BackendError,
    ChunkStore,
    Scale,
    chunk_bounds,
    ensure_ray,
    job_key,
    run_chunks,
)

__all__ = [
    "BACKENDS",
    "Backend",
    "BackendError",
    "ChunkStore",
    "Scale",
    "chunk_bounds",
    "ensure_ray",
    "job_key",
    "run_chunks",
]
