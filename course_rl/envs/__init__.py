"""The catalog of small MDPs (placeholder: being written)."""


def register_envs() -> None:
    """Register every catalog entry with Gymnasium under ``course_rl/``."""
