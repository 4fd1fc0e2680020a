"""What a person looks at: thesis-style plots of runs (``plots``) and episode videos
(``video``, the ``mujoco`` extra's imageio)."""
