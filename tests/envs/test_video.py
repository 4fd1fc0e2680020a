"""dqnlib.visual.video: GIFs written through imageio read back frame for frame."""

import numpy as np
import pytest

from dqnlib.visual.video import save_episode_video

iio = pytest.importorskip("imageio.v3")


def test_gif_round_trip_keeps_frame_count_and_size(tmp_path):
    frames = [np.full((16, 24, 3), 40 * i, np.uint8) for i in range(5)]
    path = save_episode_video(frames, tmp_path / "episode.gif", fps=10)
    back = iio.imread(path, index=None)
    assert back.shape[:3] == (5, 16, 24)
    assert back[0].mean() < back[-1].mean()  # the frames kept their order


@pytest.mark.parametrize(
    ("frames", "path", "name"),
    [
        ([np.zeros((4, 4, 3), np.uint8)], "x.png", "path"),
        ([], "x.gif", "frames"),
        ([np.zeros((4, 4), np.uint8)], "x.gif", "frames"),
        ([np.zeros((4, 4, 3), np.float32)], "x.gif", "frames"),
    ],
)
def test_bad_input_raises_value_error(tmp_path, frames, path, name):
    with pytest.raises(ValueError, match=name):
        save_episode_video(frames, tmp_path / path)
