"""One file per task; each defines ``TASK``, a :class:`sitcom_gym.envs.task.Task` subclass."""
