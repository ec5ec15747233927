# Refactoring check: every sitcom-eval method on 4 fixed validation episodes per task. Run it
# before and after a change that must not alter behaviour, then compare the two result stores
# (per-episode success, return and the SHA-1 of the executed actions):
#   python -m sitcom_gym.eval --config configs/eval_equivalence.yaml --out outputs/eval/equivalence_before
#   python -m sitcom_gym.eval --config configs/eval_equivalence.yaml --out outputs/eval/equivalence_after
#   python -m benchmarks.compare_eval_runs outputs/eval/equivalence_before outputs/eval/equivalence_after
tasks: [PutSpoonOnTowel, PutCarrotOnPlate, StackGreenOnYellow, PutEggplantInBasket]
methods: [expert, random, base, sft, sitcom-envsim, sitcom-wm, sitcom-wm-learned, sitcom-envsim-learned, sitcom-cem, sitcom-mppi]
policy: sft
episodes: 4
seed: 97000
num_candidates: [5]
horizon: [10]
backend: ray
num_cpus: 2
plots: false
videos: 0
out: outputs/eval/equivalence
