"""Config validation shared by the learners' frozen dataclasses: errors that name the field and what it allows."""


def positive_ints(cfg, *names: str) -> None:
    """Raise ValueError naming `<Class>.<field>` unless each field is an int >= 1 (bools refused)."""
    for name in names:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{type(cfg).__name__}.{name} must be a positive int, got {v!r}")
