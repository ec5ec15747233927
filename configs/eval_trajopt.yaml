# Policy-guided sampling (Algorithm 1) vs policy-free trajectory optimisation (CEM, MPPI), all on
# simulator copies with the task reward, horizon 10, on Table 1's evaluation seeds (24 episodes per
# task). Population 3 (x 3 iterations) matches SITCOM-EnvSim n=5's planning time per decision:
# measured on validation seed 90000 (put-carrot, 5 decisions each, 1 thread) as 1.21 s for n=5
# against 1.84 s for CEM population 4, i.e. ~1.4 s for 3. Population 8 gives CEM/MPPI ~2.7x the time.
#   python -m sitcom_gym.eval --config configs/eval_trajopt.yaml --backend ray --num-cpus 2
tasks: [PutSpoonOnTowel, PutCarrotOnPlate, StackGreenOnYellow, PutEggplantInBasket]
methods: [sitcom-envsim, sitcom-cem, sitcom-mppi]
policy: sft
episodes: 24
num_candidates: [5]
population: [3, 8]
horizon: [10]
temperature: 1.0
execute: plan
videos: 0
plots: false
out: outputs/eval/trajopt
store: outputs/eval/store
