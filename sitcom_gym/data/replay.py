"""Privileged labels for recorded episodes, recovered by replaying them in the simulator.

An episode collected in a WidowX env stores its task, domain and reset seed, and the envs
are deterministic, so replaying its actions from ``reset(seed)`` revisits exactly the
recorded states. Along the way the simulator can report anything it knows, such as where
the objects are, which the trainers use as auxiliary targets (the VLA's object head) without
the episode format having to carry them.
"""

from __future__ import annotations

import numpy as np

# Replayed proprio states must match the recorded ones this closely (they match bit for bit
# on one machine; the margin allows a different BLAS or CPU).
STATE_TOLERANCE = 1e-4


def object_positions(episode) -> np.ndarray:
    """World positions of the source and target objects at every observation of ``episode``.

    Args:
        episode: an :class:`~sitcom_gym.data.episodes.Episode` recorded in a WidowX env (its
            ``meta`` names ``task``, ``domain`` and ``seed``).

    Returns:
        ``(T + 1, 6)`` float32: source xyz then target xyz, aligned with ``episode.states``.

    Raises:
        ValueError: the episode lacks the metadata to replay it, or the replay does not
            reproduce the recorded states (the episode comes from other code or another env).
    """
    from sitcom_gym.envs import WidowXEnv

    missing = [k for k in ("task", "domain", "seed") if k not in episode.meta]
    if missing:
        raise ValueError(f"Episode cannot be replayed: its meta lacks {missing} (has {sorted(episode.meta)}).")
    env = WidowXEnv(episode.meta["task"], domain=episode.meta["domain"], image_size=int(episode.images.shape[1]))
    try:
        obs, _ = env.reset(seed=int(episode.meta["seed"]))
        positions = [current_object_positions(env)]
        states = [obs["state"]]
        for action in episode.actions:
            env.advance(action)  # the state of step(action), without rendering a frame nobody reads
            positions.append(current_object_positions(env))
            states.append(env.proprio_state())
    finally:
        env.close()
    error = float(np.max(np.abs(np.stack(states) - episode.states)))
    if not error <= STATE_TOLERANCE:
        raise ValueError(f"Replaying episode (task {episode.meta['task']}, seed {episode.meta['seed']}) does not "
                         f"reproduce its states: max |difference| {error:.3g} > {STATE_TOLERANCE}.")
    return np.asarray(positions, np.float32)


def current_object_positions(env) -> np.ndarray:
    """``(6,)`` source xyz then target xyz of a WidowX env now (privileged simulator state)."""
    poses = env.unwrapped.object_poses()
    return np.concatenate([poses["source"][0], poses["target"][0]])


CACHE_NAME = "object_positions.npz"


_LOADED_CACHES: dict = {}  # cache file -> (its mtime when read or written, {file name: positions})


def _read_cache(cache_path) -> dict:
    """The cache's entries, read again only when the file changed since this process last saw it."""
    mtime = cache_path.stat().st_mtime_ns if cache_path.exists() else None
    loaded_mtime, cache = _LOADED_CACHES.get(cache_path, (None, None))
    if cache is None or loaded_mtime != mtime:
        cache = {}
        if mtime is not None:
            with np.load(cache_path) as stored:
                cache = {k: stored[k] for k in stored.files}
        _LOADED_CACHES[cache_path] = (mtime, cache)
    return cache


def _write_cache(cache_path, cache: dict) -> None:
    from sitcom_gym.atomic import atomic_path

    with atomic_path(cache_path, suffix=".npz") as tmp:
        np.savez(tmp, **cache)
    _LOADED_CACHES[cache_path] = (cache_path.stat().st_mtime_ns, cache)


def cached_object_positions(path, episode) -> np.ndarray:
    """:func:`object_positions` of the episode file ``path``, cached beside it.

    The cache (``object_positions.npz`` in the episode's folder, one entry per file name,
    written atomically) saves the replay on the next run; an entry whose length does not fit
    the episode is recomputed. Each cache file is read once per process (again only if another
    process has rewritten it), so loading a folder of N episodes reads it once, not N times.
    """
    from pathlib import Path

    path = Path(path)
    cache_path = path.parent / CACHE_NAME
    cache = _read_cache(cache_path)
    hit = cache.get(path.name)
    if hit is not None and hit.shape == (len(episode) + 1, 6):
        return hit
    cache[path.name] = object_positions(episode)
    _write_cache(cache_path, cache)
    return cache[path.name]


def _positions_of_file(path) -> np.ndarray:
    from sitcom_gym.data.episodes import read_episode

    return object_positions(read_episode(path))


def fill_caches(folders, workers: int = 1, episodes=None) -> dict[str, int]:
    """Replays, in ``workers`` processes, every episode of ``folders`` that its folder's cache lacks.

    What :func:`cached_object_positions` would do one episode at a time on first use, ahead of
    time and in parallel; each folder's cache is written once, after its replays. ``episodes``, if
    given, limits the replays to these episode paths (those a trainer selected).

    Returns:
        Folder -> number of episodes replayed.

    Raises:
        ValueError: ``workers`` < 1, or an episode that does not replay (see :func:`object_positions`).
        FileNotFoundError: a folder is missing.
    """
    from pathlib import Path

    from sitcom_gym.data.episodes import list_episodes
    from sitcom_gym.trainers.common import progress

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}.")
    wanted = None if episodes is None else {Path(p) for p in episodes}
    replayed = {}
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise FileNotFoundError(f"No episode folder at {folder}.")
        cache_path = folder / CACHE_NAME
        cached = _read_cache(cache_path)
        missing = [p for p in list_episodes(folder) if p.name not in cached and (wanted is None or p in wanted)]
        if missing:
            import contextlib
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            with contextlib.ExitStack() as stack:
                mapper = map
                if workers > 1:  # spawn: forked processes must not share the replays' GL-capable envs
                    pool = stack.enter_context(ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")))
                    mapper = lambda fn, items: pool.map(fn, items, chunksize=4)  # noqa: E731
                positions = list(progress(mapper(_positions_of_file, missing), total=len(missing),
                                          desc=f"object positions {folder.name}"))
            cache = dict(_read_cache(cache_path))  # entries another process added meanwhile are kept
            cache.update({p.name: pos for p, pos in zip(missing, positions)})
            _write_cache(cache_path, cache)
        replayed[str(folder)] = len(missing)
    return replayed


def main(argv=None) -> int:
    """``python -m sitcom_gym.data.replay FOLDER ... [--workers N]``: fill the object-position caches."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(description="Replay episode folders once for their object positions "
                                                 "(the cache the VLA trainer's object head reads).")
    parser.add_argument("folders", nargs="+")
    parser.add_argument("--workers", type=int, default=1, help="replay processes")
    args = parser.parse_args(argv)
    try:
        done = fill_caches(args.folders, workers=args.workers)
    except (ValueError, FileNotFoundError) as err:
        print(f"replay: error: {err}", file=sys.stderr)
        return 2
    for folder, count in done.items():
        print(f"{folder}: {count} episodes replayed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
