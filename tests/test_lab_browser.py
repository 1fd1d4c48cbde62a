"""The grid-world lab in a real browser: headless Chromium driving JupyterLab through Selenium.

One JupyterLab server (runtime, config, data, settings and workspace folders
all in a temp folder of its own, so a clone in a 0700 folder or a home
without ~/.jupyter works) serves two generated notebooks: the dp notebook
(``course-rl notebooks --solutions``: its last cell opens the lab on the
notebook's own functions) and a one-cell notebook with a 10x10 map.  The test
runs the dp notebook, clicks "sweep" three times and reads the numbers drawn
in the cells against three sweeps of the reference computed here; turns a
cell into a wall and checks the numbers drawn are the sweeps of the edited
map (and differ), and that the reference's grid beside the notebook's own
functions shows the same numbers; runs a student folder whose backup takes
the max over actions beside the reference and checks both grids, the outlined
cells and the comparison line; takes screenshots (``$COURSE_RL_LAB_SCREENSHOT``
to keep them, e.g. docs/img/lab.png, with lab_agent.png and lab_reference.png
beside); and prints how long a sweep on the 10x10 grid takes from click to
redrawn frame, alone and with the reference's grid (a figure, never asserted).

Needs Debian's ``chromium`` and ``chromium-driver``, and the notebook extra
plus selenium (``pip install -e ".[notebook]" selenium``); without them it
skips with one line saying what is missing.  Every wait is generous (a slow,
loaded machine), nothing is timed against a limit.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

PROJECT = Path(__file__).resolve().parent.parent
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def _missing() -> str | None:
    import importlib.util

    if CHROMIUM is None or CHROMEDRIVER is None:
        return "Chromium or chromedriver missing (apt-get install chromium chromium-driver)"
    absent = [name for name in ("selenium", "anywidget", "jupyterlab") if importlib.util.find_spec(name) is None]
    if absent:
        return f"{', '.join(absent)} not installed (pip install -e \".[notebook]\" selenium)"
    return None


pytestmark = [pytest.mark.slow, pytest.mark.skipif(_missing() is not None, reason=f"browser test: {_missing()}")]

#: Seconds: generous, for a loaded machine (the dp notebook's check cell runs the public tests).
LONG_WAIT = 600
SHORT_WAIT = 120

TEN_BY_TEN = """
S.........
.##....#..
.#...H.#..
.#.....#..
...##.....
.......H..
..H..#....
.....#.##.
.#........
.#......#G
"""


#: The floor of a click's round trip here: a widget whose answer is one counter (no model, no drawing).
ECHO = '''
import anywidget, traitlets

class Echo(anywidget.AnyWidget):
    _esm = """
    function render({ model, el }) {
      const button = document.createElement("button");
      button.className = "crl-echo";
      button.textContent = "echo";
      el.append(button);
      let t0 = 0;
      button.addEventListener("click", () => { t0 = performance.now(); model.send({}); });
      model.on("change:n", () => requestAnimationFrame(() => {
        button.dataset.roundtripMs = (performance.now() - t0).toFixed(2);
        button.dataset.answered = model.get("n");
      }));
    }
    export default { render };
    """
    n = traitlets.Int(0).tag(sync=True)

    def __init__(self):
        super().__init__()
        self.on_msg(lambda widget, content, buffers: setattr(self, "n", self.n + 1))

Echo()
'''


def _max_backup() -> str:
    source = (PROJECT / "solutions" / "dp.py").read_text()
    assert source.count("    V_new = np.sum(policy * Q, axis=1)\n") == 1
    return source.replace("    V_new = np.sum(policy * Q, axis=1)\n", "    V_new = np.max(Q, axis=1)\n")


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def lab_server(tmp_path_factory):
    """A JupyterLab server on 127.0.0.1 serving a temp folder with the two notebooks; yields (url, token, folder)."""
    import nbformat

    from course_rl import notebooks

    root = tmp_path_factory.mktemp("lab_browser")
    work = root / "notebooks"
    work.mkdir()
    (work / "dp.ipynb").write_bytes(notebooks.notebook_for_module("dp", solutions=True))
    timing = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "from course_rl.lab import GridLab\n"
        f"lab = GridLab('solutions', map={TEN_BY_TEN!r}, gamma=0.95)\nlab")])
    timing.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(timing, str(work / "timing.ipynb"))
    showcase = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "from course_rl.lab import GridLab\nlab = GridLab('solutions', env_id='PolicyEvaluation-v0')\nlab")])
    showcase.metadata["kernelspec"] = timing.metadata["kernelspec"]
    nbformat.write(showcase, str(work / "showcase.ipynb"))
    # Two student folders: one whose backup takes the max over actions (value iteration's backup, a classic
    # slip), one a correct copy; the reference beside them is the course's solutions (GridLab's default here).
    for folder, dp_source in (("my_code", _max_backup()), ("correct", (PROJECT / "solutions" / "dp.py").read_text())):
        (work / folder).mkdir()
        (work / folder / "dp.py").write_text(dp_source)
        for module in ("td", "q_learning"):
            (work / folder / f"{module}.py").write_text((PROJECT / "solutions" / f"{module}.py").read_text())
    echo = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(ECHO.strip())])
    echo.metadata["kernelspec"] = timing.metadata["kernelspec"]
    nbformat.write(echo, str(work / "echo.ipynb"))
    for name, folder, where in (("reference", "my_code", "env_id='PolicyEvaluation-v0'"),
                                ("timing_twin", "correct", f"map={TEN_BY_TEN!r}, gamma=0.95")):
        book = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
            f"from course_rl.lab import GridLab\nlab = GridLab({folder!r}, {where})\nlab")])
        book.metadata["kernelspec"] = timing.metadata["kernelspec"]
        nbformat.write(book, str(work / f"{name}.ipynb"))
    settings = root / "settings" / "@jupyterlab" / "apputils-extension"
    settings.mkdir(parents=True)
    (settings / "notification.jupyterlab-settings").write_text(json.dumps({"fetchNews": "false"}))
    env = dict(os.environ)
    for variable, folder in (("JUPYTER_RUNTIME_DIR", "runtime"), ("JUPYTER_CONFIG_DIR", "config"),
                             ("JUPYTER_DATA_DIR", "data"), ("IPYTHONDIR", "ipython"),
                             ("JUPYTERLAB_WORKSPACES_DIR", "workspaces")):
        (root / folder).mkdir(exist_ok=True)
        env[variable] = str(root / folder)
    env["JUPYTERLAB_SETTINGS_DIR"] = str(root / "settings")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PROJECT), env.get("PYTHONPATH")]))
    port, token = _free_port(), "course-rl-lab-test"
    log = (root / "jupyter.log").open("w")
    server = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}", "--ip=127.0.0.1",
         f"--ServerApp.token={token}", f"--ServerApp.root_dir={work}", "--allow-root",
         "--ServerApp.port_retries=0", "--LabApp.news_url=None"],
        cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + SHORT_WAIT
    while True:
        try:
            urllib.request.urlopen(f"{url}/api/status?token={token}", timeout=5).read()
            break
        except OSError:
            if server.poll() is not None or time.monotonic() > deadline:
                log.flush()
                pytest.fail(f"JupyterLab did not start: {(root / 'jupyter.log').read_text()[-2000:]}")
            time.sleep(0.5)
    yield url, token, root
    os.killpg(server.pid, signal.SIGTERM)  # the server's own group: it and its kernels
    try:
        server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(server.pid, signal.SIGKILL)
    log.close()


@pytest.fixture(scope="module")
def browser(lab_server):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    root = lab_server[2]
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1500,1300",
                     f"--user-data-dir={root / 'chromium'}", "--disable-gpu", "--no-first-run"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_script_timeout(SHORT_WAIT)
    yield driver
    driver.quit()


def _wait(driver, condition, timeout=SHORT_WAIT, what="the page"):
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.25).until(lambda d: condition(d))
    except TimeoutException:
        raise AssertionError(f"waited {timeout} s for {what}; the page's last outputs: {_outputs(driver)}") from None


def _outputs(driver) -> str:
    """The notebook's last cell outputs, for a failure's message (an error in a cell stops Run All)."""
    from selenium.webdriver.common.by import By

    try:
        texts = [node.text for node in driver.find_elements(By.CSS_SELECTOR, ".jp-OutputArea-output")]
    except Exception as error:  # the page itself is gone: say so instead
        return f"(none readable: {type(error).__name__})"
    return " | ".join(text[-300:] for text in texts[-3:] if text) or "(no output)"


def _open_and_run_all(driver, lab_server, notebook: str, widget: str = ".crl-lab .crl-svg"):
    """Open ``notebook`` in JupyterLab, run all its cells, wait for the lab widget's first drawing; return its box
    (or the element ``widget`` itself, for another widget)."""
    from selenium.webdriver.common.by import By

    url, token, _ = lab_server
    panel = ".jp-NotebookPanel:not(.lm-mod-hidden)"  # the notebook shown: earlier ones stay open in hidden tabs
    workspace = notebook.replace(".", "-")  # a fresh workspace per notebook: no tab of another one left open
    driver.get(f"{url}/lab/workspaces/{workspace}/tree/{notebook}?reset&token={token}")
    _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, f"{panel} .jp-Cell"), LONG_WAIT,
          f"{notebook} to open")
    idle = f'{panel} .jp-Notebook-ExecutionIndicator[data-status="idle"]'
    _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, idle), LONG_WAIT, f"the kernel of {notebook} to be idle")
    for _attempt in range(3):  # "Run All Cells" is greyed until the notebook is the current widget: try again
        _accept_dialogs(driver)
        run_menu = _wait(driver, lambda d: [e for e in d.find_elements(By.CSS_SELECTOR, ".lm-MenuBar-itemLabel")
                                            if e.text == "Run"], SHORT_WAIT, "the Run menu")[0]
        run_menu.click()
        item = _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR,
                                                       'li.lm-Menu-item[data-command="runmenu:run-all"]'),
                     SHORT_WAIT, "Run All Cells")[0]
        item.click()
        try:
            _wait(driver, lambda d: [p for p in d.find_elements(By.CSS_SELECTOR, f"{panel} .jp-InputArea-prompt")
                                     if p.text.strip() not in ("", "[ ]:")], 60, "a cell to run")
            break
        except AssertionError:
            driver.find_element(By.TAG_NAME, "body").send_keys("\ue00c")  # Escape: close a menu left open
    found = _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, f"{panel} {widget}"), LONG_WAIT,
                  f"the widget of {notebook}")[0]
    if widget != ".crl-lab .crl-svg":
        return found
    return found.find_element(By.XPATH, "ancestor::div[contains(@class,'crl-lab')]")


def _accept_dialogs(driver) -> None:
    """Accept a dialog JupyterLab opens on a first start (e.g. a kernel choice), printing what it said."""
    from selenium.webdriver.common.by import By

    for dialog in driver.find_elements(By.CSS_SELECTOR, ".jp-Dialog"):
        print(f"JupyterLab dialog accepted: {' '.join(dialog.text.split())[:200]}")
        buttons = dialog.find_elements(By.CSS_SELECTOR, ".jp-Dialog-button.jp-mod-accept")
        if buttons:
            buttons[0].click()
            time.sleep(1)


def _click(driver, box, action: str, timeout=SHORT_WAIT) -> None:
    """Click the button ``action`` and wait until the widget has drawn the answer to that click."""
    from selenium.webdriver.common.by import By

    before = box.get_attribute("data-answered")
    box.find_element(By.CSS_SELECTOR, f'button[data-action="{action}"]').click()
    _wait(driver, lambda d: box.get_attribute("data-answered") not in (None, before), timeout,
          f"the answer to {action}")


def _shown_values(box, grid: str = "you") -> dict[int, tuple[str, float]]:
    """State -> (number drawn, its value) in the student's grid ("you") or the reference's ("ref")."""
    from selenium.webdriver.common.by import By

    return {int(node.get_attribute("data-state")): (node.text, float(node.get_attribute("data-v")))
            for node in box.find_elements(By.CSS_SELECTOR, f".crl-{grid} text.crl-v")}


def _reference_sweeps(mdp, count: int, source="solutions") -> np.ndarray:
    from course_rl import impl
    from course_rl.policies import uniform_random

    dp = impl.load_module(source, "dp")
    V = np.zeros(mdp.n_states)
    for _ in range(count):
        V = dp.bellman_expectation_backup(mdp, uniform_random(mdp.n_states, mdp.n_actions), V)
    return V


def _assert_drawn(shown: dict[int, tuple[str, float]], mdp, V: np.ndarray) -> None:
    live = [s for s in range(mdp.n_states) if not mdp.terminal[s]]
    assert sorted(shown) == live  # every live cell has its number; terminal cells their label instead
    for s in live:
        text, value = shown[s]
        assert value == pytest.approx(V[s], abs=1e-12), (s, text, V[s])
        assert text == (f"{V[s]:.2f}".lstrip("-") if f"{V[s]:.2f}" == "-0.00" else f"{V[s]:.2f}"), (s, text, V[s])


def test_three_sweeps_then_a_wall_and_the_stubs_greyed(browser, lab_server):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    from course_rl.envs import make_mdp
    from course_rl.lab.grid import catalog_map

    box = _open_and_run_all(browser, lab_server, "dp.ipynb")
    mdp = make_mdp("PolicyEvaluation-v0")
    for sweep in range(1, 4):
        _click(browser, box, "sweep")
        assert box.find_element(By.CSS_SELECTOR, ".crl-dpstats").get_attribute("data-sweeps") == str(sweep)
    three = _reference_sweeps(mdp, 3)
    _assert_drawn(_shown_values(box), mdp, three)
    labels = {node.text for node in box.find_elements(By.CSS_SELECTOR, ".crl-you text.crl-terminal")}
    assert labels == {"G", "H"}
    # The notebook's own functions beside the reference (solutions/): the same numbers, nothing outlined.
    _assert_drawn(_shown_values(box, "ref"), mdp, three)
    compare = box.find_element(By.CSS_SELECTOR, ".crl-compare").text
    assert compare == "after the same 3 presses: max |V_you − V_ref| = 0; policy: the same", compare
    assert not [m for m in box.find_elements(By.CSS_SELECTOR, "rect.crl-diffmark") if m.get_attribute("visibility")
                == "visible"]

    # A wall at (2, 1), the bottom row's second cell: the model is rebuilt (10 states), sweeps start again.
    Select(box.find_element(By.CSS_SELECTOR, 'select[data-field="tool"]')).select_by_value("cycle")
    before = box.get_attribute("data-answered")
    box.find_element(By.CSS_SELECTOR, '.crl-cell[data-row="2"][data-col="1"]').click()
    _wait(browser, lambda d: box.get_attribute("data-answered") != before, SHORT_WAIT, "the edit")
    assert "now a wall" in box.find_element(By.CSS_SELECTOR, ".crl-message").text
    Select(box.find_element(By.CSS_SELECTOR, 'select[data-field="tool"]')).select_by_value("off")
    for _ in range(3):
        _click(browser, box, "sweep")
    walled = catalog_map("PolicyEvaluation-v0").with_char(2, 1, "#").build()
    walled_three = _reference_sweeps(walled, 3)
    shown = _shown_values(box)
    _assert_drawn(shown, walled, walled_three)
    old_at = {mdp.grid.cells[s]: three[s] for s in range(mdp.n_states)}
    assert any(abs(old_at[walled.grid.cells[s]] - value) > 1e-3 for s, (_, value) in shown.items())

    # The agent's exercises are exercises/' stubs here: their buttons are greyed, with the demos' line.
    step = box.find_element(By.CSS_SELECTOR, 'button[data-action="agent_step"]')
    assert not step.is_enabled()
    assert "epsilon_greedy in exercises/q_learning.py is not implemented yet" in " ".join(
        node.text for node in box.find_elements(By.CSS_SELECTOR, ".crl-why"))


def test_the_reference_at_work_for_the_screenshot(browser, lab_server, tmp_path):
    """The lab on the reference: V_pi of the improved policy, its arrows, 200 episodes of Q-learning's curve."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    box = _open_and_run_all(browser, lab_server, "showcase.ipynb")
    for action in ("evaluate", "improve", "evaluate"):
        _click(browser, box, action)
    episodes = box.find_element(By.CSS_SELECTOR, 'input[data-field="episodes"]')
    episodes.clear()
    episodes.send_keys("200")
    _click(browser, box, "agent_episodes", LONG_WAIT)
    assert "200 episodes of Q-learning" in box.find_element(By.CSS_SELECTOR, ".crl-message").text
    assert box.find_elements(By.CSS_SELECTOR, ".crl-curve polyline")
    _click(browser, box, "agent_step")  # the agent on the grid, its Q as triangles, its last transition
    assert len(box.find_elements(By.CSS_SELECTOR, "polygon.crl-q")) == 4 * 9  # the 9 live cells
    assert box.find_elements(By.CSS_SELECTOR, "circle.crl-agent")
    assert not box.find_elements(By.CSS_SELECTOR, ".crl-ref svg")  # solutions beside solutions: no twin ...
    assert "is your code's own source" in box.find_element(By.CSS_SELECTOR, ".crl-refnote").text  # ... one line
    target = Path(os.environ.get("COURSE_RL_LAB_SCREENSHOT") or tmp_path / "lab.png")
    target.parent.mkdir(parents=True, exist_ok=True)
    assert box.screenshot(str(target.with_name(f"{target.stem}_agent.png")))
    before = box.get_attribute("data-seq")
    Select(box.find_element(By.CSS_SELECTOR, 'select[data-field="layer"]')).select_by_value("dp")
    _wait(browser, lambda d: box.get_attribute("data-seq") != before, SHORT_WAIT, "the DP layer")
    assert box.find_elements(By.CSS_SELECTOR, "line.crl-arrow")
    time.sleep(0.5)
    assert box.screenshot(str(target))
    assert target.stat().st_size > 5000


def test_the_reference_beside_a_buggy_backup_outlines_where_it_differs(browser, lab_server, tmp_path):
    """A student's backup that takes the max over actions, beside the reference: the two grids show each side's
    three sweeps, the cells where they differ are outlined in both, and one line gives the largest gap."""
    from selenium.webdriver.common.by import By

    from course_rl.envs import make_mdp

    box = _open_and_run_all(browser, lab_server, "reference.ipynb")
    for _ in range(3):
        _click(browser, box, "sweep")
    mdp = make_mdp("PolicyEvaluation-v0")
    theirs, mine = _reference_sweeps(mdp, 3), _reference_sweeps(mdp, 3, lab_server[2] / "notebooks" / "my_code")
    assert box.find_element(By.CSS_SELECTOR, ".crl-you").find_element(By.XPATH, "..").text.startswith(
        "your code: my_code/")
    _assert_drawn(_shown_values(box, "you"), mdp, mine)
    _assert_drawn(_shown_values(box, "ref"), mdp, theirs)
    differ = {s for s in range(mdp.n_states) if abs(mine[s] - theirs[s]) > 1e-6}
    assert differ  # the slip shows after three sweeps
    for grid in ("you", "ref"):
        outlined = {int(m.get_attribute("data-state")) for m in box.find_elements(
            By.CSS_SELECTOR, f".crl-{grid} rect.crl-diffmark") if m.get_attribute("visibility") == "visible"}
        assert outlined == differ, (grid, outlined, differ)
    compare = box.find_element(By.CSS_SELECTOR, ".crl-compare").text
    assert compare == (f"after the same 3 presses: max |V_you − V_ref| = {np.abs(mine - theirs).max():.3g}; "
                       "policy: the same (outlined where they differ)"), compare
    target = Path(os.environ.get("COURSE_RL_LAB_SCREENSHOT") or tmp_path / "lab.png")
    target = target.with_name(f"{target.stem}_reference.png")
    target.parent.mkdir(parents=True, exist_ok=True)
    time.sleep(0.5)
    assert box.screenshot(str(target))
    assert target.stat().st_size > 5000
    # The agent: my_code's q_learning is the reference's, so the two runs agree draw for draw.
    _click(browser, box, "agent_episodes", LONG_WAIT)
    compare = box.find_element(By.CSS_SELECTOR, ".crl-compare").text
    assert compare.startswith("the runs agree draw for draw (") and "max |Q_you − Q_ref| = 0;" in compare, compare
    assert len(box.find_elements(By.CSS_SELECTOR, ".crl-ref polygon.crl-q")) == 4 * 9
    assert box.find_elements(By.CSS_SELECTOR, ".crl-ref circle.crl-agent")


def _time_sweeps(browser, box, clicks: int = 8) -> dict[str, float]:
    """Medians (ms) over ``clicks`` sweeps of the figures the front end writes on its root element."""
    figures: dict[str, list[float]] = {name: [] for name in ("roundtrip", "receive", "render", "compute", "inbound",
                                                             "kernel", "outbound")}
    for _ in range(clicks):
        _click(browser, box, "sweep")
        _wait(browser, lambda d: box.get_attribute("data-roundtrip-ms"), SHORT_WAIT, "the timing")
        for name, values in figures.items():
            values.append(float(box.get_attribute(f"data-{name}-ms")))
    return {name: statistics.median(values) for name, values in figures.items()}


def test_a_sweep_on_a_10x10_grid_redraws_and_its_time_is_printed(browser, lab_server, capsys):
    """Click to redrawn frame of one sweep on the 10x10 map, alone and with the reference's grid beside it."""
    from selenium.webdriver.common.by import By

    lines = []
    for notebook, what in (("timing.ipynb", "one grid"), ("timing_twin.ipynb", "with the reference beside")):
        box = _open_and_run_all(browser, lab_server, notebook)
        _click(browser, box, "sweep")  # the first answer builds the SVG; the timed ones update it in place
        m = _time_sweeps(browser, box)
        assert len(box.find_elements(By.CSS_SELECTOR, ".crl-you text.crl-v")) > 70  # the 10x10 map's live cells
        lines.append(f"lab, 10x10 sweep, {what} (median of 8): click to redrawn frame {m['roundtrip']:.1f} ms "
                     f"(answer arrived after {m['receive']:.1f} ms: click to kernel {m['inbound']:.1f}, in the kernel "
                     f"{m['kernel']:.1f} (the model's work {m['compute']:.1f}), kernel to the browser "
                     f"{m['outbound']:.1f}; redraw {m['render']:.1f} ms)")
    button = _open_and_run_all(browser, lab_server, "echo.ipynb", "button.crl-echo")
    floor = []
    for count in range(1, 9):
        button.click()
        _wait(browser, lambda d, n=str(count): button.get_attribute("data-answered") == n, SHORT_WAIT, "the echo")
        floor.append(float(button.get_attribute("data-roundtrip-ms")))
    lines.append(f"the floor here: a widget that answers a click with one counter, click to frame "
                 f"{statistics.median(floor):.1f} ms (median of 8)")
    with capsys.disabled():
        load = os.getloadavg()[0]
        print("\n" + "\n".join(lines) + f"\n(load average {load:.2f} on {os.cpu_count()} cores)")
