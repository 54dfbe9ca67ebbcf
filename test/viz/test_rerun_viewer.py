"""The real Rerun viewer renders our recordings: screenshots under xvfb-run with Mesa llvmpipe.

Needs the Debian packages xvfb, xauth and mesa-vulkan-drivers, which `./dev test` installs:
without them these tests fail (never skip), naming the packages.
"""

from pathlib import Path
import shutil
import sys

import numpy as np
from PIL import Image  # pillow ships with rerun-sdk
import pytest


sys.path.insert(0, str(Path(__file__).resolve().parent))

from run_fixtures import synth_crash_run, write_run_mcap  # noqa: E402

from crash_analysis.cli import view
from crash_analysis.viz import rerun_logger as rl  # noqa: E402
from crash_analysis.viz import run_drawing  # noqa: E402
from crash_analysis.viz import viewer as rerun_viewer  # noqa: E402


@pytest.fixture()
def env(tmp_path):
    assert shutil.which('xvfb-run'), (
        'xvfb-run missing: apt-get install -y xvfb xauth mesa-vulkan-drivers (./dev test does)'
    )
    return rerun_viewer.viewer_env(
        config_home=tmp_path / 'xdg_config', runtime_dir=tmp_path / 'xdg_run'
    )


def pixels_near(image, rgb, tol=40):
    """Return how many pixels lie within `tol` (per channel) of `rgb`."""
    diff = np.abs(image[..., :3].astype(int) - np.array(rgb)[None, None, :])
    return int(np.count_nonzero(np.all(diff <= tol, axis=-1)))


def load(png):
    image = np.asarray(Image.open(png).convert('RGB'))
    assert image.ndim == 3 and image.shape[0] > 500 and image.shape[1] > 900, image.shape
    return image


def scene_region(image):
    # The default blueprint puts the scene in the left 3/5 of the window, above the event log.
    h, w, _ = image.shape
    return image[int(0.06 * h) : int(0.78 * h), : int(0.58 * w)]


def test_viewer_renders_vehicles_in_their_colours(tmp_path, env):
    run = synth_crash_run(0.1)
    rrd = rl.save_rrd(
        [run], tmp_path / 'run.rrd', blueprint=rl.default_blueprint([run], collapse_panels=True)
    )
    png = rerun_viewer.screenshot(rrd, tmp_path / 'run.png', window_size='1600x900', env=env)
    image = load(png)
    scene = scene_region(image)
    audi, mazda = rl.vehicle_color(0), rl.vehicle_color(1)
    n_audi, n_mazda = pixels_near(scene, audi), pixels_near(scene, mazda)
    # Both outlines, trails and trajectories are drawn: thousands of pixels each, not a blank
    # or an error screen (which has neither colour).
    assert n_audi > 2000 and n_mazda > 2000, (n_audi, n_mazda)
    # The impulse arrow is drawn in its own colour.
    assert pixels_near(scene, run_drawing.IMPULSE_COLOR) > 300
    # The outlines at contact, in their own lighter colours.
    for index in (0, 1):
        contact = run_drawing.contact_color(rl.vehicle_color(index))
        assert pixels_near(scene, contact, tol=12) > 1000
    # The grid's major lines: light grey hairlines over the dark background, across the scene.
    grey = np.all(np.abs(scene[..., :3].astype(int) - scene[..., :1]) < 6, axis=-1)
    lit = grey & (scene[..., 0] > 60) & (scene[..., 0] < 120)
    assert np.count_nonzero(lit.mean(axis=0) > 0.8) >= 4  # whole-height vertical lines
    # The plots on the right carry both vehicles' series.
    plots = image[: int(0.78 * image.shape[0]), int(0.62 * image.shape[1]) :]
    assert pixels_near(plots, audi) > 500 and pixels_near(plots, mazda) > 500
    # Not a uniform screen.
    assert image.std() > 10


def test_view_command_screenshot_of_a_comparison(tmp_path, env, monkeypatch):
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    mcaps = [
        write_run_mcap(synth_crash_run(r), tmp_path / f'paper_R{r:g}.mcap')
        for r in (0.1, 0.05, 0.01)
    ]
    png = tmp_path / 'cmp.png'
    out = tmp_path / 'cmp.rrd'
    assert (
        view.main(
            [
                *map(str, mcaps),
                '--save',
                str(out),
                '--screenshot',
                str(png),
                '--window-size',
                '1280x720',
            ]
        )
        == 0
    )
    image = load(png)
    assert image.shape[:2] in ((720, 1280), (1440, 2560))
    scene = scene_region(image)
    # Each run in its own hue family, a shade per vehicle, in the overlay.
    for run_index in range(3):
        for vehicle_index, color in enumerate(rl.run_colors(run_index, 2)):
            assert pixels_near(scene, color, tol=12) > 100, (run_index, vehicle_index)
