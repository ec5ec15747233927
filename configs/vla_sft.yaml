# SFT compact VLA: the base fine-tuned on 100 "sim"-domain expert trajectories (25 per task),
# as the paper fine-tunes OpenVLA on 100 SIMPLER trajectories. Needs sitcom_gym/checkpoints/vla_base.pt
# (configs/vla_base.yaml). The trajectories are the scripted expert's successes with 5% action noise,
# the same recipe as the bridge-domain data; collect them first with
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_demos --domain sim --noise 0.05 \
#       --episodes-per-task 25 --seed 20000
# No-op transitions are dropped, as OpenVLA drops no-op actions: each episode's idle tail (the expert
# waiting once the task is done) and the steps where the expert only inches (moves below its own
# noise level while it tests arrival). Kept, they are a fixed point where the greedy VLA stands still.
# python -m sitcom_gym.trainers.vla_sft --config configs/vla_sft.yaml   (shipped run: --num-threads 1, 18 min)
data_dirs: [outputs/data/sim_demos]
episodes_per_task: 25
trim_idle_tail: true
drop_noops: true
noop_translation: 0.006
noop_rotation: 0.06
# The expert closes / opens its gripper when an arrival test passes; the frames just before look
# alike, so each step's gripper label is the command 2 steps later (as an action chunk would see it).
gripper_lookahead: 2
init_from: sitcom_gym/checkpoints/vla_base.pt
refit_action_stats: true
object_loss_weight: 5.0
# Localisation also learns from the frames of other sim episodes (policy rollouts, their actions
# are not imitated): 100 demonstrations show only 100 scenes, too few to learn where a small
# object is (OpenVLA brings a vision backbone pretrained on web images for that). Collect with
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_scenes --domain sim --noise 0.15 \
#       --keep-failures true --episodes-per-task 100 --max-attempts-per-task 100 --seed 1000
# (sim_mixed and sim_expert: the stages of those names in configs/pipeline.yaml).
# It also learns from the frames of an earlier SFT policy's own rollouts (DAgger for the object
# head: greedy rollouts visit states the expert never shows, e.g. a gripper hovering beside the
# object, where the head of the 122a6a3 SFT was 2-6 cm off). That earlier policy is this recipe without them:
#   python -m sitcom_gym.trainers.vla_sft --config configs/vla_sft.yaml --num-threads 1 --object-loss smooth_l1 \
#       --object-pretrain-steps 0 \
#       --object-data-dirs outputs/data/sim_scenes,outputs/data/sim_mixed,outputs/data/sim_expert \
#       --out-dir outputs/runs/vla_sft_round0 --export-path ""
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_vla_rollouts --domain sim \
#       --policy outputs/runs/vla_sft_round0/policy.pt --keep-failures true --episodes-per-task 50 \
#       --max-attempts-per-task 50 --seed 30000
#   (the same with --temperature 1.0 --seed 31000 --out outputs/data/sim_vla_rollouts_t1)
object_data_dirs: [outputs/data/sim_scenes, outputs/data/sim_mixed, outputs/data/sim_expert,
                   outputs/data/sim_vla_rollouts, outputs/data/sim_vla_rollouts_t1]
# Localisation to a few millimetres takes far more steps than imitation: the object head is first
# trained alone (a step of it costs ~1/4 of a full one), with an L1 loss.
object_pretrain_steps: 12000
object_loss: l1
out_dir: outputs/runs/vla_sft
export_path: sitcom_gym/checkpoints/vla_sft.pt
# 6000 steps: same validation success as 3000 (14.1%), partial success 28.1 -> 48.4%.
steps: 6000
batch_size: 32
lr: 0.001
label_sigma_bins: 2.0
warmup_steps: 100
# No random-shift augmentation here: the sim camera is fixed, and a shifted frame moves every object
# by up to ~2 cm in the image while its position label stays put (validation: median source error
# 2.40 -> 2.03 cm, success 1.6 -> 14.1% on seeds 91000-91015). The base keeps its shift: a base
# trained without it made a worse starting point (4.7%); see docs/RESULTS.md, History, Policies.
shift_augment: 0
eval_every: 3000
eval_episodes_per_task: 3
eval_domain: sim
checkpoint_every: 250
seed: 0
num_threads: 2
