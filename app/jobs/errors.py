"""Errors a job raises to tell the queue what to do with it."""


class TransientJobError(RuntimeError):
    """A failure worth retrying (the database or a dependency blinked)."""
