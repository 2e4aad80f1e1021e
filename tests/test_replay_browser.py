"""The HTML replay in a real browser: `dreamer-drake simulate
SCENARIO --duration 0.3 --html replay.html` writes a self-contained page; headless
Chromium opens it from a file:// URL (no server: the simulate process has exited) and
  * its scene tree holds the robot's bodies, the terrain (floor, ramp, flat board) and
    the scenario overlay (CoM, its goal, the support triangle);
  * the recording is an animation of the run's length, and it plays on open: its time
    advances, past the run's length, without a click;
  * the camera looks at the robot (its target over the base, on the flat board);
  * the robot is drawn: the screenshot is not blank, and hiding the robot changes the
    pixels where it stands; its bounding box is that of the standing robot at the
    scenario's initial pose (x = 0.5 m, on the flat board).

Needs the Debian packages chromium and chromium-driver; when they are missing the test
fails, it does not skip. The browser helpers are those of tests/test_view_browser.py.
"""

from pathlib import Path
import subprocess
import tempfile
import time

import pytest

from test_view_browser import (ROBOT_BODIES, ROBOT_BOX_JS, ROBOT_PREFIX, check_robot_is_drawn,
                               dreamer_drake_command, start_chromium)

ROOT = Path(__file__).resolve().parents[1]
DURATION = 0.3
SCENE_TIMEOUT_S = 60

# Mesh paths of the scene tree (visible meshes only). No connection to wait for: the
# page replays the recording it embeds.
MESH_PATHS_JS = """
const out = [];
function walk(node, prefix, visible) {
  for (const [name, child] of Object.entries(node.children)) {
    const path = prefix + '/' + name;
    const shown = visible && child.object.visible;
    if (shown && (child.object.isMesh || child.object.isLine)) out.push(path);
    walk(child, path, shown);
  }
}
if (typeof viewer === 'undefined' || !viewer.scene_tree) return null;
walk(viewer.scene_tree, '', true);
return out;
"""

ANIMATION_JS = """
const a = viewer.animator;
return a ? [a.duration, a.playing === undefined ? null : a.playing] : null;
"""

TERRAIN_PATHS = ("/drake/visualizer/floor_visual/", "/drake/visualizer/ramp_visual/",
                 "/drake/visualizer/flat_board/")
OVERLAY_PATHS = ("/drake/overlay/com/", "/drake/overlay/com_goal/",
                 "/drake/overlay/support_triangle")


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    html = out / "replay.html"
    result = subprocess.run(
        dreamer_drake_command() + ["simulate", str(ROOT / "diagrams" / "slope_7deg.yaml"),
                                   "--duration", str(DURATION), "--html", str(html)],
        capture_output=True, text=True, timeout=900, cwd=out)
    assert result.returncode == 0, (result.returncode, result.stdout, result.stderr)
    assert "Meshcat: http://" in result.stdout, result.stdout
    return html


def wait_for_paths(driver, required):
    deadline = time.monotonic() + SCENE_TIMEOUT_S
    paths, missing = None, list(required)
    while time.monotonic() < deadline:
        paths = driver.execute_script(MESH_PATHS_JS)
        if paths is not None:
            missing = [p for p in required if not any(p in path for path in paths)]
            if not missing:
                return paths
        time.sleep(0.5)
    pytest.fail(f"after {SCENE_TIMEOUT_S} s the replay's scene tree lacks {missing}; "
                f"its paths: {None if paths is None else paths[:30]}", pytrace=False)


@pytest.mark.browser
def test_html_replay_shows_the_robot_from_a_file_url(replay, tmp_path):
    data = replay.read_bytes()
    assert len(data) > 100_000, f"replay only {len(data)} bytes"
    text = data.decode("utf-8", errors="replace")
    # Self-contained: no script or stylesheet fetched from elsewhere.
    assert "<script src=\"http" not in text and "<link href=\"http" not in text
    driver = None
    try:
        driver = start_chromium(tempfile.mkdtemp(prefix="chromium-", dir=tmp_path))
        driver.get(replay.as_uri())
        assert replay.as_uri().startswith("file://")
        required = ([ROBOT_PREFIX + body + "/" for body in ROBOT_BODIES]
                    + list(TERRAIN_PATHS) + list(OVERLAY_PATHS))
        wait_for_paths(driver, required)
        animation = driver.execute_script(ANIMATION_JS)
        assert animation is not None, "the replay has no animation"
        assert abs(animation[0] - DURATION) < 0.05, f"animation of {animation[0]} s"
        # Standing on the flat board at x = 0.5 m: about 1.5 m tall, wheels on z = 0.
        (x0, y0, z0), (x1, y1, z1) = driver.execute_script(ROBOT_BOX_JS)
        assert abs(z0) < 0.05 and 1.0 < z1 < 2.0, f"robot box z from {z0} to {z1}"
        assert x0 < 0.5 < x1 and y0 < 0 < y1, f"robot box x {x0}..{x1}, y {y0}..{y1}"
        check_robot_is_drawn(driver, tmp_path)
    finally:
        if driver is not None:
            driver.quit()


# The animation's clock and whether it plays; the camera's target in Drake's world.
PLAYING_JS = """
const a = viewer.animator;
const drake = viewer.scene_tree.children['drake'].object;
drake.updateMatrixWorld(true);
const t = viewer.controls.target.clone().applyMatrix4(drake.matrixWorld.clone().invert());
return [a.mixer.time, a.playing, t.toArray()];
"""


@pytest.mark.browser
def test_html_replay_plays_on_open_with_the_camera_on_the_robot(replay, tmp_path):
    driver = None
    try:
        driver = start_chromium(tempfile.mkdtemp(prefix="chromium-", dir=tmp_path))
        driver.get(replay.as_uri())
        wait_for_paths(driver, [ROBOT_PREFIX + "base_link/"])
        t1, playing1, target = driver.execute_script(PLAYING_JS)
        time.sleep(1.0)
        t2, playing2, _ = driver.execute_script(PLAYING_JS)
        # Nothing clicked: it plays, and goes on playing past the run's length.
        assert playing1 and playing2, (playing1, playing2)
        assert t2 > t1 + 0.5 and t2 > DURATION, f"animation time {t1} -> {t2}"
        # The camera on the standing robot (x = 0.5 m), 0.7 m above its base.
        assert abs(target[0] - 0.5) < 0.05 and abs(target[1]) < 0.05, target
        assert abs(target[2] - 0.7) < 0.05, target
    finally:
        if driver is not None:
            driver.quit()
