# `make run`: a short SITCOM evaluation with the shipped checkpoints (~2-3 minutes on 2 CPU cores):
# SFT greedy vs SITCOM-EnvSim vs SITCOM-World-Model, printing the table, each SITCOM row's gap to
# SFT with its paired standard error, and one video per method.
#   python -m sitcom_gym.eval --config configs/eval_run.yaml
# Task: the one where both SITCOM rows led SFT most clearly on validation seeds 96000-96015 of
# configs/eval_execute.yaml (execute: plan; docs/RESULTS.md, "make run"); the episodes themselves are
# evaluation seeds 100000+. Episodes: 24 (SimplerEnv's count per task), which fits the 3-minute budget:
# 40 took 201-247 s on the 2026-12-25 hosts, 24 took 120 s.
tasks: [StackGreenOnYellow]
methods: [sft, sitcom-envsim, sitcom-wm]
episodes: 24
num_candidates: [5]
horizon: [10]
backend: ray
num_cpus: 2
out: outputs/eval/run
