"""The exception of the evaluation layer."""

__all__ = ['EvaluationError']


class EvaluationError(ValueError):
    """An evaluation that cannot run as asked (unknown method, bad suite, unwritable output)."""
