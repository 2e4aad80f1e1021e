"""`dreamer-drake view` in a real browser: the Meshcat page, loaded in headless Chromium,
holds the robot in its scene tree and draws it (pixels change when the robot is hidden).
Plus the command line's errors for bad terrain options.

Needs the Debian packages chromium and chromium-driver (.ci/run installs them); when they
are missing the browser tests fail, they do not skip.
"""

import io
import os
from pathlib import Path
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import pytest

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
CHROMEDRIVER_NAMES = ("chromedriver",)
CHROME_ARGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-quic", "--no-first-run", "--disable-component-update", "--disable-sync",
    # Software WebGL (SwiftShader) for our trusted localhost page; Chromium no longer
    # falls back to it silently.
    "--enable-unsafe-swiftshader",
    "--window-size=1024,768",
)
STARTUP_TIMEOUT_S = 60
SCENE_TIMEOUT_S = 60

# Bodies of dreamer.urdf that must be drawn (MeshcatVisualizer's paths are
# /drake/visualizer/<model instance>/<body>/<model instance>/<geometry>).
ROBOT_BODIES = ("base_link", "wheel_0_link", "wheel_1_link", "wheel_2_link", "pan_plate",
                "thorax_link", "head_link", "right_upper_arm_link", "right_forearm_link",
                "hand")
ROBOT_PREFIX = "/drake/visualizer/dreamer/"


def dreamer_drake_command() -> list:
    """The console script installed next to this Python, else the module."""
    script = Path(sys.executable).parent / "dreamer-drake"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "dreamer_drake.cli"]


def find_program(names, what) -> str:
    for name in names:
        path = shutil.which(name) or (f"/usr/bin/{name}" if os.access(f"/usr/bin/{name}", os.X_OK) else None)
        if path:
            return path
    pytest.fail(f"{what} not found (looked for {', '.join(names)} on PATH and in /usr/bin): "
                "install the Debian packages chromium and chromium-driver "
                "(.ci/run does), the browser test needs them", pytrace=False)


class ViewProcess:
    """`dreamer-drake view ...` as a subprocess; .url is the Meshcat URL it printed."""

    def __init__(self, args, log_dir: Path):
        self.stderr_path = log_dir / "view.stderr"
        self._stderr = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(dreamer_drake_command() + ["view", *args],
                                     stdout=subprocess.PIPE, stderr=self._stderr, text=True)
        lines = queue.Queue()
        threading.Thread(target=lambda: [lines.put(l) for l in self.proc.stdout],
                         daemon=True).start()
        self.stdout = []
        self.url = None
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while self.url is None:
            if time.monotonic() > deadline:
                self._fail(f"no 'Meshcat: <url>' line on stdout within {STARTUP_TIMEOUT_S} s")
            try:
                line = lines.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None and lines.empty():
                    self._fail(f"exited with code {self.proc.returncode} before printing the URL")
                continue
            self.stdout.append(line)
            if line.startswith("Meshcat: "):
                self.url = line.removeprefix("Meshcat: ").strip()
        assert self.url.startswith("http://"), self.url

    def _fail(self, why):
        self.stop()
        pytest.fail(f"dreamer-drake view {why}\nstdout: {''.join(self.stdout)}\n"
                    f"stderr: {self.stderr_path.read_text()}", pytrace=False)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._stderr.close()


def start_chromium(user_data_dir: str):
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = find_program(CHROMIUM_NAMES, "Chromium")
    for arg in CHROME_ARGS + (f"--user-data-dir={user_data_dir}",):
        options.add_argument(arg)
    service = Service(executable_path=find_program(CHROMEDRIVER_NAMES, "chromedriver"))
    return webdriver.Chrome(service=service, options=options)


# The paths of the scene tree (Drake's meshcat page keeps its MeshCat.Viewer in the
# global `viewer`) whose three.js object is a visible mesh.
MESH_PATHS_JS = """
const out = [];
function walk(node, prefix, visible) {
  for (const [name, child] of Object.entries(node.children)) {
    const path = prefix + '/' + name;
    const shown = visible && child.object.visible;
    if (shown && child.object.isMesh) out.push(path);
    walk(child, path, shown);
  }
}
if (typeof viewer === 'undefined' || !viewer.connection ||
    viewer.connection.readyState !== 1) return null;
walk(viewer.scene_tree, '', true);
return out;
"""

# Show or hide the robot, then wait two animation frames so the change is rendered.
SET_ROBOT_VISIBLE_JS = """
const [visible, done] = arguments;
viewer.scene_tree.children['drake'].children['visualizer'].children['dreamer']
    .object.visible = visible;
viewer.set_dirty();
requestAnimationFrame(() => requestAnimationFrame(() => done(true)));
"""

# The robot's bounding box in Drake's world frame (meshcat's /drake is Drake's world).
ROBOT_BOX_JS = """
const THREE = MeshCat.THREE;
const drake = viewer.scene_tree.children['drake'].object;
const robot = viewer.scene_tree.children['drake'].children['visualizer']
    .children['dreamer'].object;
drake.updateMatrixWorld(true);
const box = new THREE.Box3().setFromObject(robot);
box.applyMatrix4(drake.matrixWorld.clone().invert());
return [box.min.toArray(), box.max.toArray()];
"""

# The camera's target (the orbit's centre) in Drake's world frame.
CAMERA_TARGET_JS = """
const drake = viewer.scene_tree.children['drake'].object;
drake.updateMatrixWorld(true);
return viewer.controls.target.clone().applyMatrix4(drake.matrixWorld.clone().invert()).toArray();
"""


def wait_for_robot(driver, required_paths):
    """Polls the scene tree until every path fragment in `required_paths` is in some
    mesh path; returns the mesh paths. Fails naming what is missing."""
    deadline = time.monotonic() + SCENE_TIMEOUT_S
    paths, missing = None, list(required_paths)
    while time.monotonic() < deadline:
        now = driver.execute_script(MESH_PATHS_JS)
        if now is not None:  # connected
            paths = now
            missing = [p for p in required_paths if not any(p in path for path in paths)]
            if not missing:
                return paths
        time.sleep(0.5)
    if paths is None:
        pytest.fail(f"the Meshcat page did not connect to the server within "
                    f"{SCENE_TIMEOUT_S} s (viewer.connection)", pytrace=False)
    pytest.fail(f"after {SCENE_TIMEOUT_S} s the scene tree lacks {missing}; "
                f"its {len(paths)} mesh paths: {paths[:20]}", pytrace=False)


def screenshot(driver, path: Path):
    """The page as an image (saved to `path`), in grey levels."""
    from PIL import Image
    image = Image.open(io.BytesIO(driver.get_screenshot_as_png()))
    image.save(path)
    return image.convert("L")


def check_robot_is_drawn(driver, out_dir: Path):
    """A screenshot that is not blank, and that changes where the robot is when the
    robot is hidden."""
    from PIL import ImageChops, ImageStat

    shown = screenshot(driver, out_dir / "robot_shown.png")
    std = ImageStat.Stat(shown).stddev[0]
    assert std > 10, f"screenshot looks blank (grey-level std {std:.1f} <= 10)"
    driver.execute_async_script(SET_ROBOT_VISIBLE_JS, False)
    hidden = screenshot(driver, out_dir / "robot_hidden.png")
    driver.execute_async_script(SET_ROBOT_VISIBLE_JS, True)
    diff = ImageChops.difference(shown, hidden).point(lambda v: 255 if v > 30 else 0)
    fraction = sum(diff.histogram()[255:]) / (diff.width * diff.height)
    # The standing robot covers a few percent of the default view.
    assert fraction > 0.005, (f"hiding the robot changed only {100 * fraction:.2f} % of "
                              f"the pixels: the robot is not drawn (see {out_dir})")


def run_browser_check(tmp_path, view_args, terrain_paths):
    view = ViewProcess(view_args, tmp_path)
    driver = None
    try:
        driver = start_chromium(tempfile.mkdtemp(prefix="chromium-", dir=tmp_path))
        driver.get(view.url)
        required = [ROBOT_PREFIX + body + "/" for body in ROBOT_BODIES] + list(terrain_paths)
        wait_for_robot(driver, required)
        # Standing: about 1.5 m tall, wheels on the floor (z = 0), at the origin.
        (x0, y0, z0), (x1, y1, z1) = driver.execute_script(ROBOT_BOX_JS)
        assert abs(z0) < 0.05 and 1.0 < z1 < 2.0, f"robot box z from {z0} to {z1}"
        assert x0 < 0 < x1 and y0 < 0 < y1, f"robot box x {x0}..{x1}, y {y0}..{y1}"
        # The camera looks at the robot, 0.7 m above its base.
        target = driver.execute_script(CAMERA_TARGET_JS)
        assert abs(target[0]) < 0.05 and abs(target[1]) < 0.05, target
        assert abs(target[2] - 0.7) < 0.05, target
        check_robot_is_drawn(driver, tmp_path)
        assert view.proc.poll() is None, "dreamer-drake view exited while being viewed"
    finally:
        if driver is not None:
            driver.quit()
        view.stop()


@pytest.mark.browser
def test_view_flat_in_browser(tmp_path):
    run_browser_check(tmp_path, ["--terrain", "flat", "--duration", "60"],
                      ["/drake/visualizer/floor_visual/"])


@pytest.mark.browser
def test_view_slope_in_browser(tmp_path):
    run_browser_check(tmp_path, ["--terrain", "slope", "--slope-deg", "16", "--duration", "60"],
                      ["/drake/visualizer/floor_visual/", "/drake/visualizer/ramp_visual/",
                       "/drake/visualizer/flat_board/"])


@pytest.mark.parametrize("args, option, allowed", [
    (["--terrain", "moon"], "--terrain", "'flat', 'slope', 'tilt'"),
    (["--terrain", "slope", "--slope-deg", "25"], "--slope-deg", "[0, 20"),
    (["--slope-deg", "-1"], "--slope-deg", "[0, 20"),
])
def test_view_rejects_bad_terrain_options(args, option, allowed):
    result = subprocess.run(dreamer_drake_command() + ["view", *args, "--duration", "0"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    message = result.stderr.strip()
    assert "\n" not in message, f"error is not one line: {message!r}"
    assert option in message and allowed in message, message
    assert "Meshcat" not in result.stdout, result.stdout
