# A tiny end-to-end check of sitcom-eval (about a minute on 2 CPU cores, no checkpoints needed):
#   python -m sitcom_gym.eval --config configs/eval_smoke.yaml
tasks: [PutCarrotOnPlate]
methods: [expert, random, sitcom-envsim]
policy: random
episodes: 2
num_candidates: [2]
horizon: [2]
out: outputs/eval/smoke
