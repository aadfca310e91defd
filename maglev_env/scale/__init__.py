"""Scale-out: chunked batches on the local process or on Ray (maps, evaluations, robustness, tuning).

:mod:`maglev_env.scale.backend` holds the backend abstraction (chunking, retry, resume); the maps take a
:class:`Scale` and call its methods (:func:`maglev_env.diagnostics.sweeps.analyse_grid`,
:func:`maglev_env.control.loop_map.closed_loop_map`, which import no scale code); the evaluations built on it
are here (:func:`maglev_env.scale.episodes.evaluate_chunked`, :mod:`maglev_env.scale.robustness`).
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
