# Figure (depth): success vs the rollout horizon l, n=5, EnvSim and World Model.
#   python -m sitcom_gym.eval --config configs/eval_depth.yaml --backend ray --num-cpus 2
tasks: [PutSpoonOnTowel, PutCarrotOnPlate, StackGreenOnYellow, PutEggplantInBasket]
methods: [sft, sitcom-envsim, sitcom-wm]
episodes: 24
num_candidates: [5]
horizon: [1, 3, 5, 10, 15, 20]
out: outputs/eval/depth
store: outputs/eval/store  # shared by table1/breadth/depth: common cells run once
