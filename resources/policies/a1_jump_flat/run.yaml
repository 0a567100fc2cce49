task: a1_jump_flat
note: written after training (run H4 predates run.yaml); lets play/evaluate check the task
