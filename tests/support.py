"""Shared test helpers."""


def interrupt_after(count: int):
    """An ``on_trial`` callback for run_session that acts as Ctrl-C after ``count`` trials."""
    seen = {"n": 0}

    def on_trial(i: int, n: int) -> None:
        seen["n"] += 1
        if seen["n"] == count:
            raise KeyboardInterrupt

    return on_trial
