# Table 1 of the paper on our four tasks: base, SFT, SITCOM-EnvSim, SITCOM-World-Model (oracle
# scoring), SITCOM-World-Model with the learned reward and SITCOM-EnvSim with the learned reward
# (simulator dynamics, no privileged reward); n=5, horizon 10, 24 episodes per task.
#   python -m sitcom_gym.eval --config configs/eval_table1.yaml --backend ray --num-cpus 2
tasks: [PutSpoonOnTowel, PutCarrotOnPlate, StackGreenOnYellow, PutEggplantInBasket]
methods: [base, sft, sitcom-envsim, sitcom-wm, sitcom-wm-learned, sitcom-envsim-learned]
episodes: 24
num_candidates: [5]
horizon: [10]
temperature: 1.0
execute: plan
out: outputs/eval/table1
store: outputs/eval/store  # shared by table1/breadth/depth: common cells run once
