"""Evaluation of policies: seeded rollouts, metrics, closed-loop eigenvalues, comparison reports."""
