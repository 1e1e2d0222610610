"""The exception of the benchmark layer."""

__all__ = ['BenchmarkError']


class BenchmarkError(Exception):
    """A benchmark that cannot run as asked (bad counts, unknown methods, no pairs)."""
