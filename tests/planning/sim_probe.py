"""Counts every call a planner makes into the real simulator (steps, snapshots, renders)."""

CALLS = ("step", "advance", "set_sim_state", "get_sim_state", "_render")


def probe_simulator(env, monkeypatch) -> dict:
    """Wraps the simulator methods of ``env.unwrapped`` with counters; returns the live counts.

    ``step`` calls ``advance`` and ``_render`` itself, so one real step counts one of each.
    """
    base = env.unwrapped
    counts = dict.fromkeys(CALLS, 0)
    for name in CALLS:
        real = getattr(base, name)

        def counted(*args, _real=real, _name=name, **kwargs):
            counts[_name] += 1
            return _real(*args, **kwargs)

        monkeypatch.setattr(base, name, counted)
    return counts
