# The pipeline of configs/pipeline.yaml on a tiny budget (one task, one or two episodes per
# collection, a few optimiser steps per trainer): every stage runs end to end and makes loadable
# checkpoints in about a minute. The test suite runs it (tests/trainers/test_pipeline.py):
#   python -m sitcom_gym.trainers.pipeline --config configs/pipeline_tiny.yaml --work-dir /tmp/tiny \
#       --install --install-dir /tmp/tiny/checkpoints
# Same stages, inputs and outputs as the real recipe; only the budget fields are overridden, and the
# stages run inside the pipeline's process (torch is imported once).
base: pipeline.yaml
runner: inprocess
heartbeat_s: 30
overrides:
  bridge_demos: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, keep_failures: true}, expected_minutes: 0.02}
  sim_demos: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, keep_failures: true}, expected_minutes: 0.02}
  sim_scenes: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  sim_mixed: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  sim_expert: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, keep_failures: true}, expected_minutes: 0.02}
  vla_base: {args: {steps: 3, batch_size: 4, warmup_steps: 1, eval_every: 0, checkpoint_every: 2, log_every: 1, num_threads: 1}, expected_minutes: 0.05}
  vla_sft_round0: {args: {steps: 3, batch_size: 4, object_batch_size: 4, warmup_steps: 1, eval_every: 0, checkpoint_every: 2, log_every: 1}, expected_minutes: 0.05}
  sim_vla_rollouts: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  sim_vla_rollouts_t1: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  vla_sft: {args: {steps: 3, batch_size: 4, object_batch_size: 4, object_pretrain_steps: 2, warmup_steps: 1, eval_every: 0, checkpoint_every: 2, log_every: 1, num_threads: 1}, expected_minutes: 0.05}
  sim_demos500: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, keep_failures: true}, expected_minutes: 0.02}
  dagger_rollouts: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  vla_dagger: {args: {steps: 3, batch_size: 4, warmup_steps: 1, eval_every: 0, checkpoint_every: 2, log_every: 1, num_threads: 1}, expected_minutes: 0.05}
  bridge_expert: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, keep_failures: true}, expected_minutes: 0.02}
  dynamics_pretrain: {args: {steps: 2, batch_size: 2, warmup_steps: 1, checkpoint_every: 1, log_every: 1}, expected_minutes: 0.05}
  wm_expert_noisy: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  wm_sft_t1: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  wm_sft_greedy: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  dynamics_conv: {args: {curriculum: ["1:2:2", "3:2:1"], warmup_steps: 1, checkpoint_every: 1, log_every: 1}, expected_minutes: 0.05}
  dynamics_conv_policy: {args: {curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2}, expected_minutes: 0.05}
  dynamics_conv_policy_long: {args: {curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2}, expected_minutes: 0.05}
  dynamics_arm_input: {args: {curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2, perceptual_batch: 2}, expected_minutes: 0.05}
  dynamics_arm_input_long: {args: {curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2, perceptual_batch: 2}, expected_minutes: 0.05}
  dynamics_history: {args: {curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2, perceptual_batch: 2}, expected_minutes: 0.05}
  dynamics_proprio: {args: {l_train: 2, proprio_steps: 2, proprio_batch: 4, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2, perceptual_batch: 2}, expected_minutes: 0.05}
  dynamics_proprio_joint: {args: {curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, policy_loss_frames: 2, perceptual_batch: 2}, expected_minutes: 0.05}
  vla_imagination: {args: {horizon: 2, window_stride: 4, steps: 2, batch_size: 4, warmup_steps: 1, eval_every: 0, checkpoint_every: 1, log_every: 1, num_threads: 1}, expected_minutes: 0.05}
  # two seeds (60000, 60001) so that the ranker's every-2nd-seed split has a validation episode
  reward_candidates: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 2, num_candidates: 2, max_decisions: 2}, expected_minutes: 0.05}
  reward_candidates_imagination: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 2, num_candidates: 2, max_decisions: 2}, expected_minutes: 0.05}
  reward_ranker: {args: {steps: 2, sets_per_batch: 4, val_every_nth_seed: 2, eval_every: 2, checkpoint_every: 1, log_every: 1}, expected_minutes: 0.02}
  frame_reward_candidates: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, num_candidates: 2}, expected_minutes: 0.05}
  reward_regression: {args: {steps: 3, batch_size: 8, eval_every: 3, checkpoint_every: 3, log_every: 1, val_every_nth_episode: 2, num_threads: 1}, expected_minutes: 0.02}
  reward_rank: {args: {steps: 2, batch_size: 8, rank_sets: 2, eval_every: 2, checkpoint_every: 2, log_every: 1, val_every_nth_episode: 2}, expected_minutes: 0.02}
  # the optional group gpu_world_model (run with --with gpu_world_model): on the CPU, in fp32
  wm_gpu_envsim_t1: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, num_candidates: 2, horizon: 2}, expected_minutes: 0.05}
  wm_gpu_envsim_t2: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, num_candidates: 2, horizon: 2}, expected_minutes: 0.05}
  wm_gpu_wmplan_t1: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1, num_candidates: 2, horizon: 2}, expected_minutes: 0.05}
  wm_gpu_sft_t1: {args: {tasks: [put_carrot_on_plate], episodes_per_task: 1, max_attempts_per_task: 1}, expected_minutes: 0.02}
  dynamics_gpu: {args: {device: cpu, precision: fp32, curriculum: ["2:2:2"], warmup_steps: 1, checkpoint_every: 1, log_every: 1, proprio_steps: 2, proprio_batch: 4, policy_loss_frames: 2, perceptual_batch: 2}, expected_minutes: 0.05}
