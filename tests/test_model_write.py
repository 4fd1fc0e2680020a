"""A model.pt that cannot be written is named in the error, and the old file stays."""

import subprocess
import sys

SAVE_UNDER_A_FILE_SIZE_LIMIT = """
import resource, sys
import gymnasium as gym
from dqnlib.config import config_from_dict
from dqnlib.model_io import save_model
from dqnlib.networks import build_q_network

space = gym.make("CartPole-v1").observation_space
net = build_q_network(space, 2, hidden_sizes=(256, 256))  # about 270 KB of weights
resource.setrlimit(resource.RLIMIT_FSIZE, (64_000, 64_000))  # Python ignores SIGXFSZ: EFBIG
try:
    save_model(net, config_from_dict({}), sys.argv[1], space)
except OSError as err:
    print(err)
"""


def test_a_file_too_large_is_named_and_the_old_model_stays(tmp_path):
    path = tmp_path / "model.pt"
    path.write_bytes(b"the old model")
    run = subprocess.run([sys.executable, "-c", SAVE_UNDER_A_FILE_SIZE_LIMIT, str(path)],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == (
        f"could not write {path} (File too large); the file there is as it was"
    ), run.stdout
    assert path.read_bytes() == b"the old model"
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]  # no temporary left
