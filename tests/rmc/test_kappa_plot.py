import math

from rmc.kappa_plot import PlotProcess, plot_kappa_vs_poses

CURVE = {"n_poses": [7, 8, 9, 10], "random_median": [80.0, 30.0, 20.0, math.inf],
         "random_p25": [50.0, 20.0, 15.0, 12.0], "random_p75": [150.0, 40.0, 25.0, 18.0],
         "planned_n_poses": [7, 10], "planned": [8.0, 3.5]}
LABELS = {"index": "O4", "mode": "relative", "pairs": "consecutive", "n_candidates": 100,
          "random_draws": 5}


def test_the_child_process_draws_the_png_this_process_draws(tmp_path):
    with PlotProcess() as figure:
        assert figure._child is not None
        figure.submit(tmp_path / "child.png", CURVE, **LABELS)
        figure.wait()
    plot_kappa_vs_poses(tmp_path / "here.png", CURVE, **LABELS)
    child, here = (tmp_path / "child.png").read_bytes(), (tmp_path / "here.png").read_bytes()
    assert child[:8] == b"\x89PNG\r\n\x1a\n" and child == here


def test_a_child_without_request_ends_and_a_disabled_one_draws_here(tmp_path):
    figure = PlotProcess()
    child = figure._child
    figure.close()
    assert child.returncode == 0                 # ended on end of input, nothing drawn
    with PlotProcess(enabled=False) as figure:
        figure.submit(tmp_path / "here.png", CURVE, **LABELS)
        figure.wait()
    assert (tmp_path / "here.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
