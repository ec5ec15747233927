# Receding horizon on validation seeds: execute k = 1, 2, 5 actions of the chosen plan (then replan) or
# the whole plan ("plan", the paper's setting), for EnvSim and the World Model (oracle scoring), n=5, l=10.
# One run per k, sharing the store:
#   for k in 1 2 5 plan; do python -m sitcom_gym.eval --config configs/eval_execute.yaml --execute $k \
#       --out outputs/eval/execute_$k --backend ray --num-cpus 2; done
tasks: [PutSpoonOnTowel, PutCarrotOnPlate, StackGreenOnYellow, PutEggplantInBasket]
methods: [sft, sitcom-envsim, sitcom-wm]
episodes: 4
seed: 91000  # validation seeds: the k for Table 1's extra row is chosen here, never on evaluation seeds
num_candidates: [5]
horizon: [10]
temperature: 1.0
videos: 0
store: outputs/eval/store_validation
