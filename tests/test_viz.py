"""Timeline, plots, recorded animation and the CLI's --plot/--record/--view (extra viz)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from vizdeps import need

from smoothik.cli import main
from smoothik.scenes import run_scene
from smoothik.timeline import HARD, OBSERVER_STATES, PROMOTED, timeline

CHAIN_STEPS = 80  # enough for the chain to fold onto the sphere


@pytest.fixture(scope="module")
def chain_runs():
    return {mode: run_scene("chain-sphere", mode=mode, steps=CHAIN_STEPS)
            for mode in ("none", "progressive")}


# -- timeline (no extra needed) --------------------------------------------------------------


def test_timeline_shapes_and_clearance_agree_with_the_run(chain_runs):
    run = chain_runs["progressive"]
    tl = timeline(run)
    n = len(run.setup.observers)
    assert tl.clearance.shape == tl.states.shape == (CHAIN_STEPS + 1, n)
    assert tl.level_names == ("reach", "posture")
    # The run's smallest clearance per configuration is the smallest over the observers.
    np.testing.assert_allclose(tl.clearance.min(axis=1), run.clearance, atol=1e-12)
    assert tl.zones == (0.2,)
    # Level 1 has one task: its level error is that task's error.
    np.testing.assert_allclose(tl.level_errors[:, 0], [e["tip position"] for e in run.errors])


def test_promotions_shown_are_the_runs(chain_runs):
    run = chain_runs["progressive"]
    tl = timeline(run)
    np.testing.assert_array_equal(tl.promoted[:-1].sum(axis=1), run.promoted)
    assert not tl.promoted[-1].any()
    assert (tl.states == PROMOTED).any()


def test_promotions_follow_a_moving_obstacle():
    run = run_scene("chain-moving-sphere", steps=120)  # the sphere reaches the chain
    tl = timeline(run)
    np.testing.assert_array_equal(tl.promoted[:-1].sum(axis=1), run.promoted)
    assert run.promoted.any()


def test_states_show_the_penetration_without_avoidance(chain_runs):
    tl = timeline(chain_runs["none"])
    assert (tl.states == HARD).any()
    assert not tl.promoted.any()
    assert set(tl.state_counts()) == set(OBSERVER_STATES)
    assert sum(tl.state_counts().values()) == tl.states.size


# -- missing extras (no extra needed: the import is made to fail) -----------------------------


@pytest.mark.parametrize(("flag", "module"), [("--plot", "matplotlib"), ("--record", "meshcat"),
                                              ("--view", "meshcat")])
def test_output_without_its_extra_is_one_line_and_exit_code_2(flag, module, monkeypatch, capsys,
                                                              tmp_path):
    monkeypatch.setitem(__import__("sys").modules, module, None)  # import fails
    args = ["run", "chain-sphere", "--steps", "2", flag]
    if flag != "--view":
        args.append(str(tmp_path / "out"))
    assert main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert module in lines[0] and 'pip install -e ".[viz]"' in lines[0]
    assert captured.out == ""  # refused before the scene ran


def test_cli_imports_neither_matplotlib_nor_meshcat():
    import subprocess
    import sys

    code = ("import sys, smoothik.cli as c; c.main(['run', 'chain-sphere', '--steps', '2']); "
            "bad = [m for m in ('matplotlib', 'meshcat') if m in sys.modules]; "
            "sys.exit(f'imported {bad}' if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr


# -- plots -----------------------------------------------------------------------------------


@pytest.mark.viz
def test_chain_plot_shows_the_three_modes_side_by_side(tmp_path, chain_runs):
    need("matplotlib")
    from smoothik.plots import save_scene_plots

    out = tmp_path / "chain.png"
    fig = save_scene_plots(chain_runs["progressive"], out)
    assert out.stat().st_size > 10_000
    axes = fig.get_axes()
    assert len(axes) == 6  # clearance and level errors, for none, hard, progressive
    titles = " ".join(ax.get_title() for ax in axes)
    for mode in ("none", "hard", "progressive"):
        assert f"mode {mode}" in titles
    # The zone thickness is marked on every clearance panel.
    for ax in axes[:3]:
        assert any("zone D = 0.20 m" in str(line.get_label()) for line in ax.get_lines())


@pytest.mark.viz
def test_humanoid_plot_has_one_column_and_a_line_per_level(tmp_path):
    need("matplotlib")
    from smoothik.plots import save_scene_plots

    run = run_scene("pick-a-book", steps=10)
    fig = save_scene_plots(run, tmp_path / "book.png")
    clearance, errors = fig.get_axes()
    assert len(errors.get_lines()) == 4  # feet, balance, reach, posture
    labels = [str(line.get_label()) for line in clearance.get_lines()]
    assert "buttocks" in labels and "zone D = 0.05 m" in labels


# -- recorded animation ----------------------------------------------------------------------


@pytest.mark.viz
def test_recorded_html_is_self_contained_meshcat(tmp_path, chain_runs):
    need("meshcat")
    from smoothik.viz import record

    path = record(chain_runs["progressive"], tmp_path / "chain.html")
    html = path.read_text()
    assert "new MeshCat.Viewer" in html
    assert 'id="smoothik-legend"' in html and "hard-colliding" in html
    # No external script, style or image: everything is inline or a data: URL.
    lowered = html.lower()
    assert "<script src" not in lowered and "<link" not in lowered
    commands = html.split("new MeshCat.Viewer", 1)[1]  # after three.js: the scene's commands
    assert commands.count('fetch("data:application/octet-binary;base64,') > 50
    assert commands.count("fetch(") == commands.count('fetch("data:')


@pytest.mark.viz
def test_animation_keys_agree_with_three_js_decomposition_of_mirrored_meshes():
    need("meshcat")
    from smoothik.viz.scene import _three_position_quaternion

    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.1)
    T = np.eye(4)
    T[:3, :3] = R @ np.diag([1.0, -1.0, 1.0])  # Talos' mirrored meshes: scale (1, -1, 1)
    T[:3, 3] = [0.1, 0.2, 0.3]
    pos, quat = _three_position_quaternion(T)
    # three.js: scale (−1, 1, 1) (the sign on x) and the rotation that goes with it.
    rot = pin.Quaternion(quat[3], *quat[:3]).toRotationMatrix()
    np.testing.assert_allclose(rot @ np.diag([-1.0, 1.0, 1.0]), T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(pos, [0.1, 0.2, 0.3])


@pytest.mark.viz
def test_cli_plot_and_record(tmp_path, capsys):
    need("matplotlib")
    need("meshcat")
    png, html = tmp_path / "p.png", tmp_path / "a.html"
    assert main(["run", "pick-a-book", "--steps", "5", "--plot", str(png), "--record",
                 str(html)]) == 0
    out = capsys.readouterr().out
    assert f"plots written to {png}" in out and f"animation written to {html}" in out
    assert png.stat().st_size > 10_000 and html.stat().st_size > 100_000


@pytest.mark.viz
def test_closing_a_live_viewer_stops_its_server(chain_runs):
    """The CLI's --view closes the viewer after Ctrl-C instead of leaving it to interpreter
    exit (a CI run hung there and left meshcat-server running on its ports)."""
    need("meshcat")
    from smoothik.viz import close_viewer, view

    vis = view(chain_runs["progressive"], block=False)
    server = vis.window.server_proc
    assert server is not None and server.poll() is None  # running
    close_viewer(vis)
    assert server.poll() is not None  # stopped
    assert vis.window.zmq_socket.closed
    close_viewer(vis)  # a second close is harmless
