# `make run`: a short SITCOM evaluation with the shipped checkpoints (a few minutes on 2 CPU cores):
# SFT greedy vs SITCOM-EnvSim vs SITCOM-World-Model on two tasks, printing the table, one video each.
#   python -m sitcom_gym.eval --config configs/eval_run.yaml
# Tasks: the two where both SITCOM rows led SFT most clearly on the validation seeds of
# configs/eval_execute.yaml (execute: plan); the episodes themselves are evaluation seeds 100000+.
tasks: [StackGreenOnYellow, PutEggplantInBasket]
methods: [sft, sitcom-envsim, sitcom-wm]
policy: sft
episodes: 5
num_candidates: [5]
horizon: [10]
out: outputs/eval/run
