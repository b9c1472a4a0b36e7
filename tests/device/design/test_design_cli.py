"""``exohand design search``: the ground-geometry search registered in the design CLI."""

from device.cli import main
from device.design.geometry_search import PARAM_NAMES


def test_design_search_runs_a_quick_search_and_prints_its_result(capsys):
    # One generation of a one-member population per parameter on a 10-degree grid, started
    # from the stored index geometry (feasible, so the exit status is 0).
    argv = ["design", "search", "--finger", "index", "--sizes", "50/30"]
    argv += ["--maxiter", "1", "--popsize", "1", "--step-deg", "10"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "index: objective" in out and "feasible True" in out
    for name in PARAM_NAMES:
        assert f"  {name} " in out


def test_design_search_report_prints_the_per_size_table(capsys):
    assert main(["design", "search", "--finger", "index", "--report"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| proximal / middle mm | served |")
    assert any(line.startswith("| 50 / 30 | yes |") for line in lines)
    assert any(line.startswith("| 45 / 27 |") for line in lines)
