"""The 3-D viewer (viewer.html): its data against the kinematics, ``armplan view``, and the page
itself in a real browser (Debian's chromium through Playwright for Python; skipped with the
reason when either is missing)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armplan.io import viewer
from armplan.io.viewer_capture import BROWSER_ARGS, find_chromium
from armplan.model.kinematics import fk_rp, folded_constants
from armplan_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
HAND_TOL_M = 1e-3
"""The drawn hand against trajectory.csv (the issue's bound; float32 angles in the page give
about 1e-6 m)."""
SIZE_5S_BYTES = 2_000_000
"""viewer.html of a 5 s motion of all 12 joints stays under about 2 MB."""


SCENE = """\
# problems/reach.yaml with a table under the path, a ball beside it and a cup in the hand
name: reach
chain: right
start: {right_shoulder_a: -20}
waypoints:
  - position: [0.40, -0.25, 1.05]
    segment: line
obstacles:
  - {name: table, type: box, size: [0.50, 0.80, 0.04], xyz: [0.60, 0.0, 0.78]}
  - {name: ball, type: sphere, radius: 0.08, xyz: [0.45, 0.25, 1.2]}
held_object: {name: cup, type: cylinder, radius: 0.03, length: 0.10, xyz: [0, 0, 0.05]}
seed: 1
"""


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Output folders of armplan plan: reach (one arm; with two obstacles and a held cup) and
    both_arms (both hands)."""
    base = tmp_path_factory.mktemp("viewer")
    (base / "reach.yaml").write_text(SCENE)
    for name, problem in (("reach", base / "reach.yaml"),
                          ("both_arms", PROBLEMS / "both_arms.yaml")):
        assert main(["plan", str(problem), "-o", str(base / name), "--quiet",
                     "--no-plots"]) == 0
    return base


def _page_fk(data: dict, q_full: np.ndarray) -> list[np.ndarray]:
    """The page's forward kinematics, in numpy: per chain the frames (n + 1, 4, 4)."""
    out = []
    for c in data["robot"]["chains"]:
        A = [np.array(a).reshape(4, 4) for a in c["A"]]
        T, fr = A[0], []
        for i, j in enumerate(c["joint_index"]):
            cq, sq = np.cos(q_full[j]), np.sin(q_full[j])
            T = T @ np.array([[cq, -sq, 0, 0], [sq, cq, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
            fr.append(T)
            T = T @ A[i + 1]
        fr.append(T)
        out.append(np.array(fr))
    return out


def test_folded_constants_give_the_kinematics(robot):
    rng = np.random.default_rng(3)
    for name in ("right", "left", "right_arm"):
        ch = robot.chain(name)
        A = folded_constants(ch)
        for q in rng.uniform(ch.lower, ch.upper, size=(5, ch.n)):
            T = A[0]
            for i in range(ch.n):
                c, s = np.cos(q[i]), np.sin(q[i])
                T = T @ np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) @ A[i + 1]
            R, p = fk_rp(ch, q[None])
            assert np.allclose(T[:3, :3], R[0], atol=1e-12)
            assert np.allclose(T[:3, 3], p[0], atol=1e-12)


def test_bone_cylinders_follow_the_bones(robot):
    """Each cylinder, placed by the page's kinematics, spans its bone exactly, anywhere in the
    joint limits (so the attach frame found on three configurations holds on others)."""
    from armplan.model.bones import bone_names, bone_segments

    chains = ["right", "left"]
    links = viewer.bone_links(robot, chains)
    data = {"robot": {"chains": [{"A": folded_constants(robot.chain(c)).reshape(-1, 16).tolist(),
                                  "joint_index": list(robot.chain(c).joint_index)}
                                 for c in chains]}}
    rng = np.random.default_rng(11)
    names = bone_names(robot)
    for _ in range(5):
        q = np.zeros(robot.nq)
        for c in chains:
            ch = robot.chain(c)
            q[list(ch.joint_index)] = rng.uniform(ch.lower, ch.upper)
        segs = bone_segments(robot, q[None])[0]
        frames = _page_fk(data, q)
        for L in links:
            T = np.eye(4) if L["chain"] < 0 else frames[L["chain"]][L["frame"]]
            P = T @ L["pose"]
            half = 0.5 * L["size"][1] * P[:3, 2]
            a, b = segs[names.index(L["name"])]
            assert np.allclose(P[:3, 3] - half, a, atol=1e-9), L["name"]
            assert np.allclose(P[:3, 3] + half, b, atol=1e-9), L["name"]


def test_links_colour_by_their_own_joints(robot):
    chains = ["right", "left"]
    links = viewer.bone_links(robot, chains)
    moving = robot.chain("right").joint_names
    viewer.colour_joints(robot, chains, links, moving)
    by = {L["name"]: [moving[k] for k in L["joints"]] for L in links}
    assert by["torso"] == by["shoulders"] == ["waist_w1", "waist_w2"]
    assert by["right_upper_arm"] == ["right_shoulder_a", "right_shoulder_b", "right_elbow_a"]
    assert by["right_forearm"] == ["right_elbow_b", "right_wrist_a"]
    assert by["left_upper_arm"] == [] and by["waist_post"] == []


def test_plan_writes_a_viewer_and_view_refreshes_it(outputs, capsys):
    page = outputs / "reach" / "viewer.html"
    assert "viewer.html" in json.loads((outputs / "reach" / "summary.json").read_text())["outputs"]
    before = page.stat().st_mtime_ns
    assert main(["view", str(outputs / "reach")]) == 0
    assert capsys.readouterr().out.strip() == str(page)
    assert page.stat().st_mtime_ns >= before
    text = page.read_text()
    # self-contained: no address is fetched (the only URLs are in the licence and comments)
    assert "<script src" not in text and "import(" not in text and "<link" not in text
    assert "The MIT License" in text and "three.js authors" in text


def test_plan_page_matches_the_page_from_the_csvs(outputs, tmp_path):
    """armplan plan builds the page from memory (no CSV read back); armplan view builds it from
    the CSVs: the same data to the CSV's 10 digits (float32 in the page)."""
    import base64

    assert main(["view", str(outputs / "both_arms"), "-o", str(tmp_path / "v.html")]) == 0
    a = _page_data(outputs / "both_arms" / "viewer.html")
    b = _page_data(tmp_path / "v.html")
    for key, dt in (("t", "<f8"), ("q", "<f4"), ("qd", "<f4"), ("tau", "<f4")):
        x, y = (np.frombuffer(base64.b64decode(d["motion"][key]), dt) for d in (a, b))
        assert x.shape == y.shape and np.allclose(x, y, rtol=1e-6, atol=1e-6), key
    for kind in ("commanded", "simulated"):
        assert set(a["paths"][kind]) == set(b["paths"][kind]) == {"right_hand", "left_hand"}
        for h in a["paths"][kind]:
            x, y = (np.frombuffer(base64.b64decode(d["paths"][kind][h]), "<f4") for d in (a, b))
            assert np.allclose(x, y, atol=1e-6), (kind, h)
    assert (a["links"], a["waypoints"], a["subtitle"]) == (b["links"], b["waypoints"],
                                                          b["subtitle"])


def test_output_viewer_key(tmp_path):
    """output.viewer: false in the problem file (and --no-viewer: tests/test_outputs.py lists
    a folder planned with it) leaves viewer.html out."""
    from armplan.problem import parse_problem

    doc = {"chain": "right", "waypoints": [{"position": [0.40, -0.25, 1.05]}]}
    assert parse_problem(doc).output.viewer is True
    assert parse_problem({**doc, "output": {"viewer": False}}).output.viewer is False


def test_view_open_without_a_browser(outputs, monkeypatch, capsys):
    import webbrowser

    seen = []
    monkeypatch.setattr(webbrowser, "open", lambda url: seen.append(url) or False)
    assert main(["view", str(outputs / "reach"), "--open"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert seen == [(outputs / "reach" / "viewer.html").resolve().as_uri()]
    assert out[-1].startswith("no browser to open here; open ")


def test_view_errors_are_one_line(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nowhere")]) == 2
    assert main(["view", str(tmp_path)]) == 2
    assert main(["view", str(tmp_path), "--gif", "x.gif", "--frames", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("armplan view: error: ") for e in err)
    assert "neither trajectory.csv nor sim.csv" in err[1] and "--frames" in err[2]


@pytest.mark.parametrize("change, expect", [
    (lambda s: [1, 2], "expected a JSON object"),
    (lambda s: {**s, "obstacles": [{"name": "x", "type": "box", "size": [1, 2]}]},
     "obstacles[0]"),
    (lambda s: {**s, "obstacles": {"a": 1}}, "obstacles: expected a list of shapes"),
    (lambda s: {**s, "held": [{"type": "sphere", "size": [0.1], "placement": [[1]]}]},
     "held[0]"),
    (lambda s: {**s, "obstacles": [{"type": "sphere", "size": [0.1], "link": "elbow"}]},
     "no chain of robot"),
    (lambda s: {**s, "duration_s": "soon", "max_limit_ratio": [3], "simulation": {}}, None),
])
def test_view_of_a_broken_summary(outputs, tmp_path, capsys, change, expect):
    """A hand-edited summary.json gives one line naming what is wrong (or, for the figures
    under the title, leaves them out), never a traceback."""
    d = tmp_path / "d"
    shutil.copytree(outputs / "reach", d)
    s = json.loads((d / "summary.json").read_text())
    (d / "summary.json").write_text(json.dumps(change(s)))
    code = main(["view", str(d)])
    err = capsys.readouterr().err
    if expect is None:
        assert code == 0 and err == ""
        return
    assert code == 2 and len(err.strip().splitlines()) == 1 and expect in err, err


def test_five_second_motion_is_small_and_needs_only_the_csv(tmp_path, robot, dyn):
    """A 5 s quintic move of a 7-joint chain (1 kHz, written as trajectory.csv with no
    summary, as another tool would): the page is under about 2 MB and holds 100 Hz samples."""
    import base64

    from armplan.io.export import trajectory_table
    from armplan.model.kinematics import quat_from_matrix
    from armplan.sim.motions import quintic_trajectory

    ch = robot.chain("right")
    q1 = np.array([0.3, 0.1, -0.8, -0.4, 0.2, -1.0, 0.3])
    traj = quintic_trajectory(dyn, ch, np.zeros(7), q1, 5.0)
    R, p = fk_rp(ch, traj.q)
    (tmp_path / "trajectory.csv").write_text(
        trajectory_table(traj, {"right_hand": (p, quat_from_matrix(R))}))
    path = viewer.write_viewer(tmp_path, robot=robot)
    assert path.stat().st_size < SIZE_5S_BYTES, path.stat().st_size
    # the same CSV given as a file: its page beside it, the same motion
    other = tmp_path / "elsewhere.csv"
    shutil.copy(tmp_path / "trajectory.csv", other)
    assert viewer.write_viewer(other, robot=robot) == tmp_path / "elsewhere.html"
    assert _page_data(tmp_path / "elsewhere.html")["motion"] == _page_data(path)["motion"]
    data = _page_data(path)
    assert data["motion"]["joints"] == ch.joint_names
    t = np.frombuffer(base64.b64decode(data["motion"]["t"]))
    assert len(t) == 501 and t[-1] == 5.0


def test_view_of_a_simulate_log(tmp_path, outputs, capsys):
    """A folder with only the sim.csv of 'armplan simulate --out' is viewed too."""
    log = tmp_path / "run" / "sim.csv"
    assert main(["simulate", str(outputs / "reach" / "trajectory.csv"), "--problem",
                 str(PROBLEMS / "reach.yaml"), "--out", str(log), "--controllers",
                 "computed_torque"]) == 0
    capsys.readouterr()
    assert main(["view", str(log.parent)]) == 0
    data = _page_data(log.parent / "viewer.html")
    assert data["motion"]["tau"] is not None
    assert set(data["paths"]["commanded"]) == set(data["paths"]["simulated"]) == {"right_hand"}


def test_view_of_a_csv_with_its_problem(outputs, tmp_path, capsys):
    """A bare trajectory CSV (as 'armplan check' takes) with --problem: the problem's
    obstacles, held object, waypoints and start are drawn, as plan's page draws them."""
    csv = tmp_path / "other_tool.csv"
    shutil.copy(outputs / "reach" / "trajectory.csv", csv)
    assert main(["view", str(csv), "--problem", str(outputs / "reach.yaml")]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "other_tool.html")
    a, b = _page_data(tmp_path / "other_tool.html"), _page_data(outputs / "reach" / "viewer.html")
    for key in ("obstacles", "held", "waypoints", "links"):
        assert a[key] == b[key], key
    assert a["robot"]["q_fixed"] == b["robot"]["q_fixed"] and a["title"] == "reach"


def _page_data(path: Path) -> dict:
    text = path.read_text()
    tag = '<script id="armplan-data" type="application/json">'
    start = text.index(tag) + len(tag)
    return json.loads(text[start:text.index("</script>", start)])


# ------------------------------------------------------------------ in a real browser

def _playwright():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    return sync_playwright


@pytest.fixture(scope="module")
def browser():
    sync_playwright = _playwright()
    if sync_playwright is None:
        pytest.skip("Playwright for Python is not installed (pip install -e '.[test]')")
    exe = find_chromium()
    if exe is None:
        pytest.skip("no chromium on PATH (apt-get install chromium; .ci/run installs it)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=BROWSER_ARGS)
        yield b
        b.close()


class Page:
    """A viewer page and what its console said."""

    def __init__(self, browser, html: Path):
        self.messages: list[tuple[str, str]] = []
        self.page = browser.new_page(viewport={"width": 900, "height": 560})
        self.page.on("console", lambda m: self.messages.append((m.type, m.text)))
        self.page.on("pageerror", lambda e: self.messages.append(("pageerror", str(e))))
        self.page.goto(html.resolve().as_uri())
        self.page.wait_for_function("window.armplanViewer && window.armplanViewer.ready",
                                    timeout=20000)

    def errors(self) -> list[tuple[str, str]]:
        return [m for m in self.messages if m[0] in ("error", "pageerror")]

    def slide_to(self, s: float) -> float:
        """Move the time slider as a user does (value + input event); the time it shows."""
        return self.page.evaluate("""s => { const el = document.getElementById('time');
            el.value = String(s); el.dispatchEvent(new Event('input', {bubbles: true}));
            return window.armplanViewer.state.time; }""", s)

    def hand(self, name: str) -> np.ndarray:
        return np.array(self.page.evaluate("n => window.armplanViewer.handPosition(n)", name))

    def pixels(self) -> dict:
        """Read the drawn canvas back (WebGL readPixels): how many pixels differ from the
        background and a coarse colour count."""
        return self.page.evaluate("""() => {
            const v = window.armplanViewer; v.draw();
            const gl = v.renderer.getContext();
            const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
            const px = new Uint8Array(w * h * 4);
            gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
            const bg = v.scene.background; const br = bg.r * 255, bgc = bg.g * 255, bb = bg.b * 255;
            let fg = 0; const colours = new Set();
            for (let i = 0; i < px.length; i += 4) {
              if (Math.abs(px[i] - br) + Math.abs(px[i + 1] - bgc) + Math.abs(px[i + 2] - bb) > 40) fg++;
              colours.add((px[i] >> 4) << 8 | (px[i + 1] >> 4) << 4 | (px[i + 2] >> 4));
            }
            return {w, h, foreground: fg / (w * h), colours: colours.size};
        }""")

    def close(self):
        self.page.close()


@pytest.fixture(scope="module")
def pages(browser, outputs):
    """One loaded page per output folder, shared by the tests of this module."""
    opened: dict[str, Page] = {}

    def get(name: str) -> Page:
        if name not in opened:
            opened[name] = Page(browser, outputs / name / "viewer.html")
        return opened[name]

    yield get
    for pg in opened.values():
        pg.close()


@pytest.mark.parametrize("name", ["reach", "both_arms"])
def test_page_loads_and_draws(pages, name):
    pg = pages(name)
    px = pg.pixels()
    assert pg.errors() == []
    assert px["w"] > 300 and px["h"] > 300
    # the robot, grid and paths cover a part of the canvas, in more than a few colours
    assert 0.02 < px["foreground"] < 0.9, px
    assert px["colours"] > 20, px
    names = pg.page.evaluate("window.armplanViewer.scene.children.map(o => o.name)")
    assert sum(n.startswith("link:") for n in names) >= 5
    if name == "reach":  # every camera (on one scene: software WebGL is slow)
        for view in ("front", "side", "top"):
            pg.page.evaluate("v => window.armplanViewer.view(v)", view)
            assert pg.pixels()["foreground"] > 0.01, view
    assert pg.errors() == []


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    header = [h.split("[")[0].strip() for h in path.read_text().splitlines()[0].split(",")]
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.parametrize("name", ["reach", "both_arms"])
def test_slider_puts_the_hand_where_the_csv_says(pages, outputs, robot, name):
    """Moving the slider to a time of trajectory.csv draws each hand (read from the page's
    scene graph) within 1 mm of the CSV's hand columns and of the FK of its joint angles, at
    rows on and between the page's samples."""
    header, data = _csv(outputs / name / "trajectory.csv")
    summary = json.loads((outputs / name / "summary.json").read_text())
    t = data[:, 0]
    rng = np.random.default_rng(5)
    rows = sorted({0, len(t) - 1, *rng.choice(len(t), 10, replace=False).tolist()})
    pg = pages(name)
    worst = 0.0
    for k in rows:
        shown = pg.slide_to(float(t[k]))
        assert abs(shown - t[k]) < 1e-9
        for hand in summary["hands"]:
            csv_p = data[k, [header.index(f"{hand}.{a}") for a in "xyz"]]
            chain = robot.chain("right" if hand.startswith("right") else "left")
            q = np.zeros(robot.nq)
            for j, v in summary["fixed_joints"].items():
                q[robot.joint_names.index(j)] = v
            for j in summary["joints"]:
                q[robot.joint_names.index(j)] = data[k, header.index(f"{j}.q")]
            _, p = fk_rp(chain, q[list(chain.joint_index)][None])
            drawn = pg.hand(hand)
            assert np.linalg.norm(csv_p - p[0]) < 1e-6
            worst = max(worst, float(np.linalg.norm(drawn - csv_p)))
    assert worst < HAND_TOL_M, worst
    assert pg.errors() == []


def test_obstacles_and_held_object_are_drawn(pages):
    """The problem's obstacles and held cup (through summary.json) are meshes of the scene
    and change the picture where they are; the cup moves with the hand."""
    pg = pages("reach")
    names = pg.page.evaluate("window.armplanViewer.scene.children.map(o => o.name)")
    assert {"obstacle:table", "obstacle:ball", "held:cup"} <= set(names)
    pg.page.evaluate("window.armplanViewer.view('iso')")
    with_obs = pg.pixels()["foreground"]
    pg.page.evaluate("""() => { for (const o of window.armplanViewer.scene.children)
        if (o.name.startsWith('obstacle:')) o.visible = false; }""")
    without = pg.pixels()["foreground"]
    assert with_obs - without > 0.01, (with_obs, without)
    end = pg.page.evaluate("window.armplanViewer.timeRange()")[1]
    for s in (0.0, end):
        pg.slide_to(s)
        cup = np.array(pg.page.evaluate("""() => { const v = window.armplanViewer;
            v.scene.updateMatrixWorld(true);
            const m = v.scene.getObjectByName('held:cup').matrixWorld.elements;
            return [m[12], m[13], m[14]]; }"""))
        hand = pg.hand("right_hand")
        assert 0.049 < np.linalg.norm(cup - hand) < 0.051  # 5 cm along the tool z
    pg.page.evaluate("""() => { for (const o of window.armplanViewer.scene.children)
        if (o.name.startsWith('obstacle:')) o.visible = true; }""")
    assert pg.errors() == []


def test_play_pause_and_speed(pages):
    pg = pages("reach")
    pg.slide_to(0.0)
    pg.page.select_option("#speed", "0.5")
    pg.page.click("#play")
    pg.page.wait_for_function("window.armplanViewer.state.time > 0.05", timeout=5000)
    pg.page.click("#play")
    assert pg.page.evaluate("window.armplanViewer.state.playing") is False
    assert pg.page.evaluate("window.armplanViewer.state.speed") == 0.5
    assert pg.errors() == []


def test_gif_and_png_commands(browser, outputs, tmp_path, monkeypatch):
    """armplan view --gif/--png (on this module's browser: Playwright's sync API allows one
    instance per thread)."""
    from contextlib import contextmanager

    from PIL import Image

    from armplan.io import viewer_capture

    @contextmanager
    def page_here(width=960, height=600):
        page = browser.new_page(viewport={"width": width, "height": height})
        try:
            yield page
        finally:
            page.close()

    monkeypatch.setattr(viewer_capture, "browser_page", page_here)
    gif, png = tmp_path / "m.gif", tmp_path / "s.png"
    assert main(["view", str(outputs / "both_arms"), "--gif", str(gif), "--frames", "3",
                 "--png", str(png), "--camera", "front"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 3
    with Image.open(png) as im:
        assert im.size == (1200, 700)
