"""`dreamer-drake simulate` in a real browser: headless Chromium on the live Meshcat page
of a short balance_push run (a strong push early, so the base travels ~20 cm), with
--keep-open:
  * the run starts once the page is open (--wait-for-page);
  * while the robot is pushed, the camera's target stays over the robot's base as
    the page draws it, and moves with it (the page does not draw during the run: on
    software WebGL it would fall behind the run's messages);
  * at the end the camera frames the base's whole path, its target over the middle of
    the path the base travelled (from the run's --log), not where the robot started;
  * the controls are the running skill's: a slider per gain of balance (not of other
    skills: no hand_base.kp), each at balance's value (posture.kp 30, not hold's 100),
    no Start button for the skill that runs;
  * after the run the process stays and the page keeps the run's replay, playing.

Needs the Debian packages chromium and chromium-driver; when they are missing the test
fails, it does not skip. The browser helpers are those of tests/test_view_browser.py.
"""

import queue
import subprocess
import tempfile
import threading
import time

import numpy as np
import pytest

from dreamer_drake.controller.paper_skills import builtin_skills
from test_view_browser import dreamer_drake_command, start_chromium




DURATION = 3.0
START_TIMEOUT_S = 120
RUN_TIMEOUT_S = 600
ARGS = ["simulate", "balance_push", "--duration", str(DURATION), "--keep-open",
        "--wait-for-page", "--log", "run.npz",
        # Slowed, for the page (busy a while with the robot's meshes) to see the
        # push as it happens.
        "--realtime", "0.08",
        "--set", "disturbances.pushes[0].force=[120.0, 0.0, 0.0]",
        "--set", "disturbances.pushes[0].start_time=1.5"]

# The camera's target and the base_link's origin, both in Drake's world frame (z up;
# meshcat's three.js scene is y up, /drake holds Drake's world).
CAMERA_AND_BASE_JS = """
if (typeof viewer === 'undefined' || !viewer.connection ||
    viewer.connection.readyState !== 1) return null;
const node = viewer.scene_tree.children['drake'];
const base = node && node.children['visualizer'] &&
    node.children['visualizer'].children['dreamer'] &&
    node.children['visualizer'].children['dreamer'].children['base_link'];
if (!base) return null;
const THREE = MeshCat.THREE;
node.object.updateMatrixWorld(true);
const toDrake = node.object.matrixWorld.clone().invert();
const p = new THREE.Vector3().setFromMatrixPosition(base.object.matrixWorld).applyMatrix4(toDrake);
const t = viewer.controls.target.clone().applyMatrix4(toDrake);
return [t.toArray(), p.toArray()];
"""

NO_RENDER_JS = """
viewer.drawing = viewer.render;
viewer.render = function() { viewer.needs_render = false; };
"""
RENDER_JS = "viewer.render = viewer.drawing; viewer.set_dirty();"

# The page's controls: sliders with their values, buttons by name.
CONTROLS_JS = """
const out = {sliders: {}, buttons: []};
for (const [name, c] of Object.entries(viewer.gui_controllers)) {
  const v = c.getValue();
  if (typeof v === 'number') out.sliders[name] = v; else out.buttons.push(name);
}
return out;
"""

ANIMATION_TIME_JS = "const a = viewer.animator; return [a.mixer.time, a.playing, a.duration];"


class Run:
    """The simulate process; its stdout lines are read as they come."""

    def __init__(self, tmp_path):
        self.stderr = open(tmp_path / "simulate.stderr", "w")
        self.proc = subprocess.Popen(dreamer_drake_command() + ARGS, stdout=subprocess.PIPE,
                                     stderr=self.stderr, text=True, cwd=tmp_path)
        self.lines, self.stdout = queue.Queue(), []
        threading.Thread(target=lambda: [self.lines.put(l) for l in self.proc.stdout],
                         daemon=True).start()

    def wait_for(self, prefix, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.05)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            self.stdout.append(line)
            if line.startswith(prefix):
                return line
        pytest.fail(f"no line '{prefix}...' from simulate (exit {self.proc.poll()}):\n"
                    f"{''.join(self.stdout)}", pytrace=False)

    def finished(self, prefix) -> bool:
        while not self.lines.empty():
            line = self.lines.get()
            self.stdout.append(line)
            if line.startswith(prefix):
                return True
        return False

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.stderr.close()


@pytest.mark.browser
def test_live_page_frames_the_robot_and_shows_the_running_skill(tmp_path):
    # The browser first: it takes longer to start than the run to begin.
    driver = start_chromium(tempfile.mkdtemp(prefix="chromium-", dir=tmp_path))
    run = Run(tmp_path)
    try:
        url = run.wait_for("Meshcat: ", START_TIMEOUT_S).split()[1]
        run.wait_for("waiting for a browser at ", START_TIMEOUT_S)
        time.sleep(6.0)
        run.stderr.flush()
        assert "progress:" not in (tmp_path / "simulate.stderr").read_text(), \
            "the run started before the page was open"
        assert run.proc.poll() is None
        driver.get(url)
        # Software WebGL on a loaded machine renders a frame in seconds, and the page
        # then falls behind the run's messages: no drawing during the run (the
        # messages still set the scene and the camera).
        driver.execute_script(NO_RENDER_JS)
        samples = []  # (camera target, base) in Drake's world, while the run goes on
        while not run.finished("Meshcat keeps the run's replay"):
            assert run.proc.poll() is None, "".join(run.stdout)
            now = driver.execute_script(CAMERA_AND_BASE_JS)
            if now is not None:
                samples.append(np.array(now))
            time.sleep(0.2)
        driver.execute_script(RENDER_JS)
        assert len(samples) >= 10, f"only {len(samples)} views of the page during the run"
        targets = np.array([t for t, _ in samples])
        bases = np.array([b for _, b in samples])
        # The camera moved with the base: several targets along its travel, each one
        # over the base (within the follow threshold plus one update's travel), 0.7 m
        # above it.
        assert np.ptp(bases[:, 0]) > 0.08, f"the page saw the base move {np.ptp(bases[:, 0])} m"
        assert len({round(x, 4) for x in targets[:, 0]}) >= 3, f"camera targets {targets[:, 0]}"
        assert np.ptp(targets[:, 0]) > 0.05, f"camera target x {targets[:, 0]}"
        gap = np.linalg.norm(targets[:, :2] - bases[:, :2], axis=1)
        assert np.max(gap) < 0.1, f"camera target off the base by {np.max(gap):.3f} m"
        assert np.all(np.abs(targets[:, 2] - bases[:, 2] - 0.7) < 0.05), targets[:, 2]
        with np.load(tmp_path / "run.npz") as log:
            base = np.array([log["base_x"], log["base_y"], log["base_z"]])
        travel = np.ptp(base[0])
        assert travel > 0.12, f"the push moved the base only {travel:.3f} m"
        expected = (base.min(axis=1) + base.max(axis=1)) / 2 + [0.0, 0.0, 0.7]
        # The page may still be working through the run's messages: it gets there.
        deadline = time.monotonic() + 120
        target = None
        while time.monotonic() < deadline:
            now = driver.execute_script(CAMERA_AND_BASE_JS)
            if now is not None:
                target = np.array(now[0])
                if np.allclose(target, expected, atol=0.03):
                    break
            time.sleep(0.5)
        assert target is not None, "the page never showed the robot"
        np.testing.assert_allclose(target, expected, atol=0.03)
        assert abs(target[0] - base[0, 0]) > 0.05, "the camera stayed where the robot started"

        # The controls: balance's gains at balance's values, only.
        controls = driver.execute_script(CONTROLS_JS)
        balance = {k: v for k, v in builtin_skills()["balance"].Parameters().items()
                   if k.endswith((".kp", ".kd"))}
        assert set(controls["sliders"]) == set(balance), controls
        for key, value in balance.items():
            assert controls["sliders"][key] == pytest.approx(value, abs=0.05), key
        assert "hand_base.kp" not in controls["sliders"]
        assert "Emergency stop" in controls["buttons"], controls
        assert "Start balance" not in controls["buttons"], controls

        # --keep-open: the process stays, the page holds the replay and plays it.
        t1 = driver.execute_script(ANIMATION_TIME_JS)
        time.sleep(1.5)
        t2 = driver.execute_script(ANIMATION_TIME_JS)
        assert run.proc.poll() is None, "simulate exited despite --keep-open"
        assert abs(t2[2] - DURATION) < 0.05, f"replay of {t2[2]} s"
        assert t2[1] and t2[0] > t1[0] + 1.0, f"replay not playing: {t1} -> {t2}"
    finally:
        driver.quit()
        run.stop()
