"""Environment files (YAML), at the top of the repository, shipped as ``ta40_task.envs``."""
