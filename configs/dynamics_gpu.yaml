# A world model sized for one GPU (not run yet: no GPU has trained it, and nothing says it plans
# better than the shipped one until it is validated as docs/RESULTS.md's rule asks).
# The shipped architecture family (conv U-Net with FiLM, arch conv_film, with the shipped model's
# inputs: the arm painted at the predicted state, a background frame, the previous step and the
# proprio MLP) at twice the width and with more blocks, trained from scratch in one run, with the
# shipped line's losses (pixel L1 with motion weighting, state L1, shift-tolerant LPIPS and the
# policy-consistency loss of the VLA that proposes when SITCOM plans) from the first step, over
# a longer unroll curriculum, on the shipped line's data plus episodes from the states the
# planners visit. The shipped line took the losses and inputs on in successive fine-tunes
# (configs/pipeline.yaml); having them all from the start is this recipe's untested choice.
#
# Run: configs/pipeline.yaml's optional group gpu_world_model (its four collections, then this),
#   python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --with gpu_world_model
# or, with the data and the VLA it reads already made,
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_gpu.yaml
# Data beyond the shipped line's three folders (configs/dynamics_conv.yaml), each 100 episodes a
# task, failures kept, the World Model's proposal VLA (outputs/runs/vla_imagination/policy.pt, shipped as vla_sft_imagination.pt) proposing:
#   wm_gpu_envsim_t1, wm_gpu_envsim_t2: SITCOM-EnvSim's executed plans, temperature 1 and 2 (seeds 3000, 4000)
#   wm_gpu_wmplan_t1: SITCOM-World-Model's (the shipped world model, oracle scoring), temperature 1 (seed 6000)
#   wm_gpu_sft_t1: the VLA's own rollouts at temperature 1 (seed 6500)
#
# Size and time (2026-12-25, code of 46d509a):
# - model: 5.16 M parameters (the shipped one: 1.22 M); 917 MFLOP per imagined frame forward
#   (benchmarks/world_model_speed.py's count: matmuls and convolutions), so ~2.75 GFLOP a trained
#   frame (forward + backward ~ 3x the forward); the losses' networks add ~12 GFLOP a step (LPIPS:
#   1.14 GFLOP a frame pair, 8 pairs every 2nd step, plus its backward into the prediction; the
#   frozen VLA: 141 MFLOP a frame pair, 16 pairs a step, plus its backward).
# - steps: 40 000 (64, 96, 192 and 320 frames a step in the four phases: 7.94 M trained frames,
#   ~7x the ~1.1 M of all the shipped line's runs), ~22 PFLOP in all, then the proprio MLP's fit
#   (12 000 small steps: 6.1 min on 2 CPU threads for the shipped model, configs/pipeline.yaml).
# - CPU, MEASURED on a BUSY host (2 cores, load average 3-5 from other jobs beside it), fp32, 1
#   process x 2 threads, 12 real sim episodes (outputs/data/sim_demos500), the shipped VLA in the
#   policy loss:
#     python -m benchmarks.training_throughput --trainers dynamics --processes 1 \
#         --dynamics-config configs/dynamics_gpu.yaml --data outputs/data/sim_demos500 --episodes 12 \
#         --unroll 10 --batch-size 8 --warmup 1 --steps 5 --set dynamics.policy_loss_policy=sitcom_gym/checkpoints/vla_sft_imagination.pt
#   10-step windows, batch 8 (80 frames): 5.32 s a step median, 5.11 s min (0.19-0.20 steps/s);
#   batch 16 (160 frames): 16.8 s median, 9.32 s min (0.06-0.11 steps/s). From the least disturbed
#   steps, ~0.9 s + 53 ms a frame: 4.3, 6.0, 11.0 and 17.7 s a step in the four phases (the last
#   0.056 steps/s), ~126 CPU hours (5 days) for the 40 000 steps; the host's typical steps were up
#   to 1.8x slower. Not measured on an idle host (benchmarks/training_throughput.py is the command).
# - GPU: an ESTIMATE, no GPU has run this. FLOPs alone: 22 PFLOP at an H100's ~990 TFLOP/s dense
#   bf16 peak is 23 s, at a plausible 5-20% of it for convolutions this small (64x64 frames,
#   96-192 channels) 2-8 min: the arithmetic does not bound this run. What does is serial work a
#   GPU does not remove: the arm painter (MuJoCo, one CPU thread) renders one frame per trained
#   frame, and each unroll step waits for it. It took 1.35-1.47 ms a frame here (Mesa's software
#   EGL, busy host; a GPU's EGL may render faster, not measured): ~3.1 h for 7.94 M frames. With
#   ~10-20 min of GPU work (FLOPs, and kernel launches: ~40 000 steps x up to 10 unrolled model
#   steps, forward and backward), expect ~3.5 h on one GPU (pipeline.yaml's expected_minutes: 210).
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
            outputs/data/wm_gpu_envsim_t1, outputs/data/wm_gpu_envsim_t2, outputs/data/wm_gpu_wmplan_t1,
            outputs/data/wm_gpu_sft_t1]
out_dir: outputs/runs/dynamics_gpu
holdout_every: 10
seed: 0
device: cuda
precision: bf16
num_threads: 4  # the CPU side: batch gathering and the losses' bookkeeping (the painter is one thread)
curriculum: ["1:64:8000", "3:32:8000", "6:32:8000", "10:32:16000"]
max_minutes: 0
lr: 1.0e-3
warmup_steps: 500
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 0.0
perceptual: stlpips_alex_shift_tolerant
perceptual_weight: 16.0
perceptual_batch: 8
perceptual_every: 2
state_weight: 2.0
policy_loss_policy: outputs/runs/vla_imagination/policy.pt
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
proprio_steps: 12000
proprio_batch: 256
proprio_lr: 1.0e-3
checkpoint_every: 500
arch: conv_film
conv_film:
  image_size: 64
  patch_size: 4
  channels: 96
  encoder_blocks: 2
  middle_blocks: 4
  decoder_blocks: 3
  cond_dim: 256
  arm_input: sim
  background: true
  history: true
  proprio_hidden: 512
