"""Seconds per SITCOM planning decision vs. the number of candidates (the paper's Table 3).

    python -m benchmarks.planning_time                       # SFT VLA, shipped world model
    python -m benchmarks.planning_time --candidates 1,5 --repeats 5 --start-seeds 90000,90001,90002

A decision is what one ``SITCOM.step`` spends before it acts: **sampling the n first
actions** from the policy (one batched call at ``--temperature``) **plus** ``planner.plan``
(all n rollouts of ``--horizon`` steps and their scoring). For each n it is timed
``--repeats`` times from each of the start states (64x64 put-carrot env reset with each of
``--start-seeds``, validation seeds by default), after one untimed warm-up decision, for:

* EnvSim: simulator snapshots, task reward (privileged state);
* World Model + learned reward: pure imagination, no simulator;
* World Model + oracle: imagination, then every plan replayed in the simulator (without
  rendering: the replay needs no frames).

Prints a Markdown table of the median (min) over all timed decisions, the median time of
the first-action sampling alone (included in the table), and the machine load; then the
arithmetic floor of the world-model planner: the counted FLOPs of one candidate (horizon
policy calls, the first being the sampling, and horizon dynamics steps) times n, over the
machine's measured matmul throughput. A compute-bound decision cannot run faster than that.

The floor for each n is a row of the table, with the World Model + learned reward decision's
ratio to it. The matmul throughput is measured before and after the timings, and the faster of
the two makes the floor. ``--device`` puts the world model, and a VLA policy, on a device
(``sitcom_gym.devices`` names; one the machine lacks is an error): their arithmetic counts
against that device's matmul rate (a policy without ``to`` stays on the CPU and counts against
the CPU's). ``--precision bf16`` steps the world model under bfloat16 autocast (opt-in, not
bitwise float32): the run then replans a fixed set of decisions (``--agreement-decisions``
seeded draws of first actions per start state and n) in both precisions and prints how many
choose the same candidate.

Then EnvSim's copy method against the one the SITCOM authors' code uses (``--replay-steps``,
``--only-replay`` for just this): at steps 10 and 50 of one greedy episode, the same decision
(n=5, same first actions, identical plans checked) planned with simulator snapshots and with
candidate envs rebuilt and replaying the episode's action history; their ratio per decision.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from benchmarks.flops import count_flops, matmul_gflops
from benchmarks.timing import check_repeats, median_min, repeat_times
from sitcom_gym.catalog import ACTION_DIM, STATE_DIM, VALIDATION_SEED_START

AGREEMENT_SEED = 7  # first draw of the decisions on which a precision's plans are compared


def build_policy(name: str, env):
    if name == "noise":  # planner overhead only: a free policy
        from sitcom_gym.policies.adapters import CallablePolicy

        return CallablePolicy(lambda obs: np.zeros(7, np.float32), noise_std=0.01, seed=0), "zero action + noise"
    from sitcom_gym.policies.adapters import load_policy

    return load_policy(name, seed=0), f"VLA {name!r}"


def build_world_model(name: str):
    from sitcom_gym.catalog import SHIPPED_WORLD_MODELS
    from sitcom_gym.planning.imagined import load_world_model
    from sitcom_gym.world_model.dynamics import build_dynamics_model, load_packaged

    if name == "untrained":  # same architecture and cost as the shipped model
        return build_dynamics_model(load_packaged("finetuned").config).eval(), "untrained (shipped architecture)"
    return load_world_model(name), (f"shipped {name!r}" if name in SHIPPED_WORLD_MODELS else name)


PARTS = ("policy", "steps", "score")  # where a decision's time goes: see time_decisions


def time_decisions(planner, env, starts, policy, n: int, horizon: int, repeats: int, temperature: float):
    """``repeats`` decisions from each start ``(sim state, obs)``: their seconds, the first-action
    sampling's seconds, and each decision's :data:`PARTS`: all its policy calls (the sampling
    included), the rollout steps without them (world-model steps or simulator steps) and the scoring."""
    from sitcom_gym.planning.base import replicate_observation

    def decision(state, obs):
        env.set_sim_state(state)
        t0 = time.perf_counter()
        first = policy.sample(replicate_observation(obs, n), temperature=temperature)
        t1 = time.perf_counter()
        timings = planner.plan_first_actions(env, obs, first, policy, horizon).timings
        parts = {"policy": t1 - t0 + timings["policy"], "steps": timings["rollout"] - timings["policy"],
                 "score": timings["score"]}
        return time.perf_counter() - t0, t1 - t0, parts

    decision(*starts[0])  # warms caches up; not counted
    timed = [decision(state, obs) for state, obs in starts for _ in range(repeats)]
    return [t for t, _, _ in timed], [s for _, s, _ in timed], [p for _, _, p in timed]


# ---------------------------------------------------------------------- snapshot vs replay copies
class ReplayCopies:
    """The copy the SITCOM authors' code uses, as a rollout backend: rebuild and replay.

    Every candidate gets a freshly built env, reset with the episode's seed, that replays
    the episode's actions so far (``history``) before its rollout starts.
    """

    def __init__(self, make_env, seed: int):
        self.make_env, self.seed, self.history = make_env, seed, []

    def start(self, real_env, obs, n: int) -> None:
        self._envs = []
        for _ in range(n):
            env = self.make_env()
            env.reset(seed=self.seed)
            for a in self.history:
                env.step(a)
            self._envs.append(env)
        self._obs, self._infos, self._done = [obs] * n, [None] * n, np.zeros(n, bool)

    def step(self, actions):
        from sitcom_gym.planning.base import BatchStep
        from sitcom_gym.policies.protocol import stack_observations

        rewards = np.zeros(len(self._envs))
        for i in np.flatnonzero(~self._done):
            self._obs[i], rewards[i], self._done[i], _, self._infos[i] = self._envs[i].step(actions[i])
        return BatchStep(stack_observations(self._obs), rewards, self._done.copy(), list(self._infos))

    def stop(self) -> None:
        for env in getattr(self, "_envs", []):
            env.close()
        self._envs = []

    def idle_actions(self, actions):
        from sitcom_gym.envs import WidowXEnv

        return WidowXEnv.idle_actions(actions)


def snapshot_vs_replay(policy, task: str, seed: int, steps: list[int], n: int, horizon: int, repeats: int) -> dict:
    """Seconds per decision of EnvSim with snapshots vs with rebuild-and-replay copies, at given episode steps.

    The episode runs greedily with ``policy``; at each step in ``steps`` both planners plan from
    the same state with the same first actions (checked to give identical plans), after one
    untimed warm-up decision.
    """
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.base import replicate_observation
    from sitcom_gym.planning.factory import EnvSimPlanner
    from sitcom_gym.planning.policy_guided import PolicyGuidedPlanner

    def make_env():
        return WidowXEnv(task, image_size=64)

    env = make_env()
    obs, _ = env.reset(seed=seed)
    replay = ReplayCopies(make_env, seed)
    snapshot, replayed = EnvSimPlanner(reward="task"), PolicyGuidedPlanner(replay, "task")
    snapshot.plan_first_actions(env, obs, policy.sample(replicate_observation(obs, n), temperature=1.0), policy,
                                horizon)  # warm-up (first policy calls), not timed
    out = {}
    for step in range(max(steps) + 1):
        if step in steps:
            times = {"snapshot": [], "replay": []}
            for _ in range(repeats):
                first = policy.sample(replicate_observation(obs, n), temperature=1.0)
                results = {}
                for name, planner in (("snapshot", snapshot), ("replay", replayed)):
                    t0 = time.perf_counter()
                    results[name] = planner.plan_first_actions(env, obs, first, policy, horizon)
                    times[name].append(time.perf_counter() - t0)
                same = (np.array_equal(results["snapshot"].actions, results["replay"].actions)
                        and np.array_equal(results["snapshot"].scores, results["replay"].scores))
                if not same:
                    raise AssertionError(f"replay copies planned differently from snapshots at step {step}")
            out[step] = {name: median_min(t)[0] for name, t in times.items()}
            print(f"  step {step:3d}: snapshot {out[step]['snapshot']:.3f} s, replay {out[step]['replay']:.3f} s, "
                  f"replay / snapshot {out[step]['replay'] / out[step]['snapshot']:.1f}", flush=True)
        action = policy.act(obs)
        replay.history.append(np.asarray(action, np.float32))
        obs, *_ = env.step(action)
    env.close()
    return out


def print_snapshot_vs_replay(out: dict, n: int, horizon: int, repeats: int) -> None:
    print(f"\nEnvSim seconds per planning decision by copy method (n={n}, horizon {horizon}, median of {repeats}; "
          f"identical plans)\n")
    print("| episode step | snapshots (mj_getState/mj_setState) | rebuild + replay history | replay / snapshot |")
    print("|---|---|---|---|")
    for step, row in out.items():
        print(f"| {step} | {row['snapshot']:.3f} | {row['replay']:.3f} | {row['replay'] / row['snapshot']:.1f} |")


def plan_agreement(reference, candidate, env, starts, policy, n: int, horizon: int, temperature: float,
                   decisions: int) -> tuple[int, int]:
    """How many of a fixed set of decisions choose the same candidate with ``candidate`` as with ``reference``.

    The set: from each start state, ``decisions`` draws of n first actions, the policy reseeded
    with :data:`AGREEMENT_SEED` + the draw's index before each (so every run draws the same
    ones); both planners plan each draw. Returns ``(same chosen index, decisions compared)``.
    """
    from sitcom_gym.planning.base import replicate_observation

    same = total = 0
    for state, obs in starts:
        for k in range(decisions):
            policy.seed(AGREEMENT_SEED + k)
            first = policy.sample(replicate_observation(obs, n), temperature=temperature)
            chosen = []
            for planner in (reference, candidate):
                env.set_sim_state(state)
                chosen.append(int(np.argmax(planner.plan_first_actions(env, obs, first, policy, horizon).scores)))
            same += chosen[0] == chosen[1]
            total += 1
    return same, total


def dynamics_seconds(model, n: int, device, precision: str, calls: int = 5) -> float:
    """Median wall seconds of one batched dynamics step of ``n`` frames (at the mean state, after a warm-up)."""
    import torch

    from benchmarks.flops import synchronize
    from sitcom_gym.devices import autocast

    s = model.image_size
    frames = torch.rand(n, 3, s, s, generator=torch.Generator().manual_seed(0)).to(device)
    state, action = model.state_mean.expand(n, STATE_DIM).clone(), torch.zeros(n, ACTION_DIM, device=device)

    def call(_):
        with torch.inference_mode(), autocast(device, precision):
            model.step(frames, state, action)
        synchronize(device)

    return median_min(repeat_times(call, calls))[0]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", default="1,5,10,15,20,25")
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=5, help="timed decisions per start state and n (>= 5)")
    parser.add_argument("--start-seeds", default=",".join(str(VALIDATION_SEED_START + i) for i in range(3)),
                        help="reset seeds of the start states (>= 3; default: validation seeds)")
    parser.add_argument("--temperature", type=float, default=1.0, help="first-action sampling temperature")
    parser.add_argument("--policy", default="sft", help="'sft', 'base', a checkpoint path, or 'noise'")
    parser.add_argument("--world-model", default="finetuned", help="'finetuned', 'base', 'untrained' or a checkpoint path")
    parser.add_argument("--reward-checkpoint", default=None,
                        help="learned reward (reward_ranker) checkpoint (default: the shipped reward_ranker.pt)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu",
                        help="where the world model and a VLA policy run: auto, cpu, cuda, cuda:N or mps "
                             "(sitcom_gym.devices); the learned reward and the simulator stay on the CPU")
    parser.add_argument("--precision", default="fp32",
                        help="the world model's precision: fp32 (default) or bf16 (autocast; opt-in, not bitwise "
                             "fp32: the run counts the decisions whose chosen candidate moves)")
    parser.add_argument("--agreement-decisions", type=int, default=3,
                        help="with --precision bf16: draws of first actions per start state and n on which the "
                             "chosen candidate is compared with fp32's")
    parser.add_argument("--skip", default="", help="comma-separated planners to skip: envsim,wm_learned,wm_oracle")
    parser.add_argument("--replay-steps", default="10,50",
                        help="episode steps at which EnvSim's snapshot copies are timed against rebuild-and-replay "
                             "copies (n=5; empty: skip)")
    parser.add_argument("--only-replay", action="store_true", help="time only the snapshot vs replay comparison")
    args = parser.parse_args(argv)
    check_repeats(args.repeats)
    seeds = [int(s) for s in args.start_seeds.split(",") if s]
    if len(seeds) < 3:
        raise SystemExit(f"--start-seeds needs >= 3 start states, got {seeds}.")

    import torch

    import sitcom_gym  # noqa: F401
    from sitcom_gym.devices import check_precision, resolve_device
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.factory import EnvSimPlanner, WorldModelPlanner
    from sitcom_gym.planning.reward_ranker import RankerReward
    from sitcom_gym.world_model.env import WorldModelEnv

    device = resolve_device(args.device)  # an unknown or absent device fails here, before any work
    check_precision(args.precision, device)
    torch.set_num_threads(args.threads)
    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    starts = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        starts.append((env.get_sim_state(), obs))
    policy, policy_name = build_policy(args.policy, env)
    replay_steps = [int(s) for s in args.replay_steps.split(",") if s]
    if args.only_replay:
        comparison = snapshot_vs_replay(policy, "put_carrot_on_plate", seeds[0], replay_steps, 5, args.horizon,
                                        args.repeats)
        print_snapshot_vs_replay(comparison, 5, args.horizon, args.repeats)
        return comparison
    model, model_name = build_world_model(args.world_model)
    cpu = torch.device("cpu")
    model = model.to(device)
    policy_device = device if callable(getattr(policy, "to", None)) else cpu  # a callable policy has no model
    if policy_device != cpu:
        policy.to(device)
    wm_env = WorldModelEnv.from_gym_env(model, env, precision=args.precision)
    learned = RankerReward(args.reward_checkpoint)
    planners = {
        "envsim": EnvSimPlanner(reward="task"),
        "wm_learned": WorldModelPlanner(wm_env, reward=learned),
        "wm_oracle": WorldModelPlanner(wm_env, reward="oracle"),
    }
    for skip in filter(None, args.skip.split(",")):
        planners.pop(skip)
    counts = [int(c) for c in args.candidates.split(",")]

    # The floor's throughput, measured before and after the timings; the better of the two is used
    # (a shared machine slows some measurements down: the faster rate gives the lower floor).
    peaks = {"before": {}, "after": {}}

    def measure_peaks(when):
        peaks[when] = {"cpu": matmul_gflops(), "device": matmul_gflops(device=device) if device != cpu else None}

    measure_peaks("before")
    load_before = os.getloadavg()
    table = {name: {} for name in planners}  # name -> n -> (median, min) seconds per decision
    parts = {}  # n -> part -> median seconds of World Model + learned reward decisions
    sampling = {}  # n -> median seconds of the first-action sampling (pooled over planners)
    for n in counts:
        samples = []
        for name, planner in planners.items():
            times, sample_times, decision_parts = time_decisions(planner, env, starts, policy, n, args.horizon,
                                                                 args.repeats, args.temperature)
            if name == "wm_learned":
                parts[n] = {part: median_min([p[part] for p in decision_parts])[0] for part in PARTS}
            table[name][n] = median_min(times)
            samples += sample_times
            print(f"  n={n:3d} {name:10s} {table[name][n][0]:.3f} s (min {table[name][n][1]:.3f})", flush=True)
        sampling[n] = median_min(samples)[0]
    load_after = os.getloadavg()
    measure_peaks("after")
    cpu_peak = max(p["cpu"] for p in peaks.values()) * 1e9
    device_peak = cpu_peak if device == cpu else max(p["device"] for p in peaks.values()) * 1e9

    # Why the world model's time grows with n: its forward pass is compute-bound.
    step_seconds = {n: dynamics_seconds(model, n, device, args.precision) for n in (counts[0], counts[-1])}

    # The floor: arithmetic per candidate step (policy on the imagined frame + one dynamics step).
    from sitcom_gym.planning.base import replicate_observation

    policy_flops = 0.0
    if hasattr(policy, "encode_observations"):  # the VLA; a callable policy has no arithmetic to count
        inputs = [None if x is None else x.to(policy_device)
                  for x in policy.encode_observations(replicate_observation(starts[0][1], 1))]
        policy_flops = count_flops(policy.model, lambda: policy.model(*inputs))
    s = model.image_size
    dynamics_flops = count_flops(model, lambda: model.step(torch.rand(1, 3, s, s, device=device),
                                                           torch.zeros(1, STATE_DIM, device=device),
                                                           torch.zeros(1, ACTION_DIM, device=device)))
    # A decision calls the policy `horizon` times (the first-action sampling, then horizon - 1 greedy
    # steps) and steps the dynamics `horizon` times; the learned reward's one batched call is left
    # out of the floor.
    policy_peak = device_peak if policy_device != cpu else cpu_peak
    floor_per_candidate = args.horizon * (policy_flops / policy_peak + dynamics_flops / device_peak)
    floors = {n: n * floor_per_candidate for n in counts}

    labels = {"envsim": "EnvSim (task reward)", "wm_learned": "World Model + learned reward",
              "wm_oracle": "World Model + oracle replay"}
    where = f"on {device}, {args.precision}"
    print(f"\nSeconds per planning decision (first-action sampling + plan), horizon {args.horizon}, median (min) of "
          f"{args.repeats} x {len(seeds)} start states (seeds {', '.join(map(str, seeds))}) "
          f"(policy: {policy_name}; world model: {model_name}, {where}; {args.threads} torch threads; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; "
          f"load average {load_before[0]:.1f} -> {load_after[0]:.1f})\n")
    print("| planner | " + " | ".join(f"n={n}" for n in counts) + " | n=max / n=min (medians) |")
    print("|---|" + "---|" * (len(counts) + 1))
    for name, row in table.items():
        ratio = row[counts[-1]][0] / row[counts[0]][0]
        print(f"| {labels[name]} | " + " | ".join(f"{row[n][0]:.2f} ({row[n][1]:.2f})" for n in counts)
              + f" | {ratio:.2f} |")
    print("| of which first-action sampling (median) | " + " | ".join(f"{sampling[n]:.3f}" for n in counts)
          + " | |")
    print("| FLOP floor | " + " | ".join(f"{floors[n]:.3g}" for n in counts) + " | |")
    if "wm_learned" in table:
        print("| World Model + learned reward / floor (medians) | "
              + " | ".join(f"{table['wm_learned'][n][0] / floors[n]:.2f}" for n in counts) + " | |")
    if parts:
        print(f"\nWhere a World Model + learned reward decision's time goes, seconds (medians), against each part's "
              f"floor:\n")
        print("| n | policy calls (sampling + rollout) | their floor | world-model steps (dynamics, arm painter, env) "
              "| their floor | learned reward |")
        print("|---|---|---|---|---|---|")
        for n, row in parts.items():
            policy_floor = n * args.horizon * policy_flops / policy_peak
            steps_floor = n * args.horizon * dynamics_flops / device_peak
            print(f"| {n} | {row['policy']:.3f} | {policy_floor:.3g} | {row['steps']:.3f} | {steps_floor:.3g} | "
                  f"{row['score']:.3f} |")
    print(f"\nDynamics-model step, wall seconds per call ({where}, median of 5): " + ", ".join(
        f"batch {n}: {t * 1000:.1f} ms ({n * dynamics_flops / t / 1e9:.0f} GFLOP/s)" for n, t in step_seconds.items())
          + f" (x{step_seconds[counts[-1]] / step_seconds[counts[0]]:.1f})")
    rates = " and ".join(f"{p['cpu']:.0f}" + (f" (device {p['device']:.0f})" if p["device"] else "") + f" {when}"
                         for when, p in peaks.items())
    n_max = counts[-1]
    print(f"Arithmetic per candidate: policy {policy_flops / 1e6:.1f} MFLOP x {args.horizon} + dynamics "
          f"{dynamics_flops / 1e6:.1f} MFLOP x {args.horizon} = "
          f"{args.horizon * (policy_flops + dynamics_flops) / 1e9:.2f} GFLOP; matmul throughput {rates} the timings, "
          f"GFLOP/s ({args.threads} threads, 1024x1024; the faster is used), so a world-model "
          f"decision at n={n_max} takes at least {floors[n_max]:.3f} s")
    if "wm_learned" in table:
        base = table["wm_learned"][counts[0]][0]
        print(f"time(n={n_max}) / time(n={counts[0]}) < 3 with the learned reward needs n={n_max} under "
              f"{3 * base:.3f} s (3 x the median): the floor is {'below' if floors[n_max] < 3 * base else 'above'} "
              f"that, {floors[n_max] / base:.2f} x time(n={counts[0]}) even at 100% of matmul peak")
    if args.precision != "fp32" and "wm_learned" in table:
        reference = WorldModelPlanner(WorldModelEnv.from_gym_env(model, env), reward=learned)
        print(f"\nChosen candidate, {args.precision} against fp32 (World Model + learned reward, the same first "
              f"actions; {args.agreement_decisions} draws x {len(seeds)} start states per n):")
        for n in (n for n in counts if n > 1):  # one candidate leaves nothing to choose
            same, total = plan_agreement(reference, planners["wm_learned"], env, starts, policy, n, args.horizon,
                                         args.temperature, args.agreement_decisions)
            print(f"  n={n}: the same in {same} of {total} decisions")
    env.close()
    if replay_steps:
        comparison = snapshot_vs_replay(policy, "put_carrot_on_plate", seeds[0], replay_steps, 5, args.horizon,
                                        args.repeats)
        print_snapshot_vs_replay(comparison, 5, args.horizon, args.repeats)
    return table


if __name__ == "__main__":
    main()
