# Figure (breadth): success vs the number of candidates n, horizon 10, EnvSim and World Model.
#   python -m sitcom_gym.eval --config configs/eval_breadth.yaml --backend ray --num-cpus 2
tasks: [PutSpoonOnTowel, PutCarrotOnPlate, StackGreenOnYellow, PutEggplantInBasket]
methods: [sft, sitcom-envsim, sitcom-wm]
episodes: 24
num_candidates: [1, 5, 10, 15, 20, 25]
horizon: [10]
out: outputs/eval/breadth
store: outputs/eval/store  # shared by table1/breadth/depth: common cells run once
