# The SFT VLA improved by DAgger (shipped as vla_sft.pt, the policy "sft": EnvSim's proposal policy),
# fine-tuned on 500 sim demonstrations (125 per task; the first 25 are SFT's 100) and on the SFT VLA's own greedy rollouts, every visited state relabelled by the
# state-feedback expert (envs/expert.py StateFeedbackExpert: its phase read from the simulator state,
# so it labels states the demonstrations never show, such as a dropped object). The labels follow
# the demonstrations' conventions: the same no-op and idle-tail filtering and gripper lookahead.
# It starts from SFT@8c730a2 (configs/vla_sft.yaml's recipe; the pipeline's vla_sft stage):
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_demos500 --domain sim --noise 0.05 \
#       --episodes-per-task 125 --max-attempts-per-task 200 --seed 20000
#   python -m sitcom_gym.trainers.collect --out outputs/data/dagger_1 --policy outputs/vla_sft_8c730a2.pt \
#       --labeller expert --keep-failures true --episodes-per-task 75 --max-attempts-per-task 75 --seed 40000
#   python -m sitcom_gym.trainers.vla_sft --config configs/vla_dagger.yaml
# The shipped run (2026-12-25, 2 threads beside an evaluation): ~5 min of object-position replays, then 4000
# steps in ~32 min. A second round (its own rollouts relabelled, 2000 more steps on all three folders) did
# worse on validation seeds (docs/RESULTS.md, "The proposal policy").
data_dirs: [outputs/data/sim_demos500, outputs/data/dagger_1]
init_from: outputs/vla_sft_8c730a2.pt
refit_action_stats: false  # keep the SFT's action bins: its token head starts where it was
trim_idle_tail: true
drop_noops: true
noop_translation: 0.006
noop_rotation: 0.06
gripper_lookahead: 2
object_loss_weight: 5.0
object_loss: l1
object_pretrain_steps: 0
out_dir: outputs/runs/vla_dagger
export_path: ""
steps: 4000
batch_size: 32
lr: 3.0e-4
label_sigma_bins: 2.0
warmup_steps: 100
shift_augment: 0
eval_every: 0
checkpoint_every: 250
seed: 0
num_threads: 2
