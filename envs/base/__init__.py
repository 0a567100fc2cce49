"""Base jump task: JumpEnv and its config classes."""
