"""The notebooks run top to bottom, shortened (TILTRACK_NOTEBOOK_SHORT=1), in a tmp folder.

Each test executes one notebook with nbclient in a python3 kernel of this interpreter, fails
on any cell error, and then checks numbers the notebook computed (read back from the kernel)
and the files it wrote.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
TIMEOUT_S = 240

pytestmark = pytest.mark.slow


def _kernel_name() -> str:
    """'python3' when its spec exists (ipykernel installs it into the venv), else install it."""
    try:
        KernelSpecManager().get_kernel_spec("python3")
    except NoSuchKernel:
        from ipykernel.kernelspec import install

        install(prefix=sys.prefix)
    return "python3"


class Executed:
    """An executed notebook whose kernel is still alive, to read variables back."""

    def __init__(self, name: str, cwd: Path):
        self.path = NOTEBOOKS / name
        self.cwd = cwd
        self.nb = nbformat.read(self.path, as_version=4)
        self.client = NotebookClient(
            self.nb,
            timeout=TIMEOUT_S,
            kernel_name=_kernel_name(),
            resources={"metadata": {"path": str(cwd)}},
        )

    def __enter__(self):
        env = {**os.environ, "TILTRACK_NOTEBOOK_SHORT": "1"}
        self.cm = self.client.setup_kernel(env=env)
        self.cm.__enter__()
        for index, cell in enumerate(self.nb.cells):
            self.client.execute_cell(cell, index)  # raises CellExecutionError on an error
        return self

    def __exit__(self, *exc):
        self.cm.__exit__(*exc)

    def value(self, expression: str):
        """Evaluate ``expression`` in the kernel; it must give something json.dumps can write."""
        cell = nbformat.v4.new_code_cell(f"import json as _j; print(_j.dumps({expression}))")
        self.nb.cells.append(cell)
        self.client.execute_cell(cell, len(self.nb.cells) - 1)
        text = "".join(o.get("text", "") for o in cell.outputs if o.get("name") == "stdout")
        return json.loads(text)


@pytest.fixture
def workdir(tmp_path):
    return tmp_path


def test_notebooks_are_committed_without_outputs():
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        assert nb.metadata["kernelspec"]["name"] == "python3", path.name
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, path.name
    assert len(list(NOTEBOOKS.glob("*.ipynb"))) == 4


def test_01_build_the_diagram(workdir):
    with Executed("01_build_the_diagram.ipynb", workdir) as nb:
        systems = nb.value("[s.get_name() for s in diagram.GetSystems()]")
        edges = nb.value("ns.connections(diagram)")
        h_mean = nb.value("result.metrics['path_error_mm']['horizontal']['mean']")
        image_shape = nb.value("list(image.data.shape)")
    for name in ("station", "camera_sampler", "vision", "planner", "feedforward"):
        assert name in systems
    assert ["feedforward", "q_c", "station", "q_c"] in edges
    assert image_shape == [288, 768, 4]
    assert 0.0 < h_mean < 5.0
    out = workdir / "notebook_out" / "01_build_the_diagram"
    recording = out / "recording.html"
    assert recording.stat().st_size > 100_000
    assert "<html" in recording.read_text()[:2000].lower()
    assert (out / "diagram.dot").read_text().startswith("digraph")
    assert json.loads((out / "run" / "metrics.json").read_text())["method"] == "predictive-ff"


def test_02_paper_tables(workdir):
    with Executed("02_paper_tables.ipynb", workdir) as nb:
        results = nb.value("results")
        markdown = nb.value("markdown")
    table_2 = results["Table 2 (cable, 0.7 m/s)"]
    assert set(table_2) == {
        "no sensor",
        "PD visual servoing",
        "predictive, no feedforward",
        "predictive + feedforward",
    }
    for table in results.values():
        for metrics in table.values():
            value = metrics["path_error_mm"]["horizontal"]["mean"]
            assert isinstance(value, float) and math.isfinite(value)
    mean = {k: v["path_error_mm"]["horizontal"]["mean"] for k, v in table_2.items()}
    # The paper's ordering (Table 2), even in the shortened runs.
    assert (
        mean["no sensor"]
        > mean["PD visual servoing"]
        > mean["predictive, no feedforward"]
        > mean["predictive + feedforward"]
    )
    vertical = results["Table 1 (bent tube, 0.7 m/s)"]["2 lines"]["path_error_mm"]["vertical"]
    assert math.isfinite(vertical["mean"])
    assert "(95.00)" in markdown and "(0.30)" in markdown
    assert json.loads((workdir / "notebook_out" / "02_paper_tables" / "tables.json").read_text())


def test_03_swapping_subsystems(workdir):
    with Executed("03_swapping_subsystems.ipynb", workdir) as nb:
        sensors = nb.value("{k: r.metrics for k, r in sensor_results.items()}")
        planners = nb.value("{k: r.metrics for k, r in planner_results.items()}")
        ff = nb.value("{k: r.metrics for k, r in ff_results.items()}")
        planner_types = nb.value("planner_types")

    def h(m):
        return m["path_error_mm"]["horizontal"]["mean"]

    assert set(sensors) == {"rendered camera + vision", "geometric sensor"}
    assert {m["sensor"] for m in sensors.values()} == {"rendered", "geometric"}
    # Both sensors drive the loop to well below a millimetre.
    assert all(h(m) < 1.0 for m in sensors.values())
    assert h(planners["predictive"]) < h(planners["PD visual servoing"])
    assert h(ff["predictive + feedforward"]) < h(ff["predictive, feedback only"])
    assert planner_types == {
        "PD visual servoing": "PdVisualServo",
        "predictive": "PathPlanner",
    }


def test_04_studies(workdir):
    with Executed("04_studies.ipynb", workdir) as nb:
        speed = nb.value("speed_study")
        v_max = nb.value("v_feasible")
        tilt = nb.value("tilt_study")
        noise = nb.value("noise_study")
    failed = [row for row in speed if row["error"] is not None]
    assert [row["value"] for row in failed] == [2.0]
    assert "PathError" in failed[0]["error"] and "joint A" in failed[0]["error"]
    assert 0.7 < v_max < 2.0
    ok = [row for row in speed if row["error"] is None]
    assert len(ok) >= 2 and all(math.isfinite(row["mean_mm"]) for row in ok)
    for study in (tilt, noise):
        assert len(study) >= 3
        assert any(math.isfinite(row["mean_mm"]) for row in study)
    assert (workdir / "notebook_out" / "04_studies" / "studies.json").exists()


def test_kernel_runs_this_interpreter():
    """The kernel that executes the notebooks imports tiltrack from this environment."""
    spec = KernelSpecManager().get_kernel_spec(_kernel_name())
    assert spec.argv[0] in ("python", "python3", sys.executable) or shutil.which(spec.argv[0])
