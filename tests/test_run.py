"""`heapfoam run` end to end on a coarse mesh: real OpenFOAM, real archives, real plots."""

import pytest

from pipeline import archive
from tests.conftest import in_process, require_openfoam, scene_file, the_run_folder

pytestmark = pytest.mark.foam


def test_run_every_stage_then_again_without_openfoam(tmp_path):
    require_openfoam()
    mesh = 'level = "coarse"\nmax_periods = 4\nperiodic_tolerance = 0.01'
    scene_file(tmp_path, "square-15hz", "square-e2e", mesh)
    first = in_process("run", "scene.toml", "--np", "1", cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    folder = the_run_folder(tmp_path / "runs")
    root, heaps = folder.root, folder.heaps
    assert root.name.startswith("square-e2e-")
    for name in ("pressure.nc", "pressure-potential.nc"):
        assert (root / name).is_file(), name
    for name in ("heap-theory.nc", "heap-foam.nc", "heap-potential.nc", "compare.png"):
        assert (heaps / name).is_file(), name
    assert (heaps / "centre-height.png").is_file() and folder.summary.is_file()
    foam = archive.read(root / "pressure.nc")
    assert foam.attrs["tier"] == "foam" and foam.sizes["time_s"] == 2 * 48  # 2 periods fitted
    assert 1.8 < foam.attrs["projection_ratio"] < 2.5  # measured 2.13 on this mesh
    heap = archive.read(heaps / "heap-foam.nc")
    assert heap.attrs["pressure"] == "foam" and heap.attrs["stop"] == "repose"
    # the harmonic extension of the surface profile against the sampled porous zone: on this
    # mesh the stop times differ by 2.5 % and the centre heights by 6.5 % (measured), the
    # sampled field's vertical gradient at the surface being the less resolved
    extension = in_process(
        "heap", "scene.toml", "--pressure", "foam", "--field", "extension", cwd=tmp_path
    )
    assert extension.returncode == 0, extension.stderr[-3000:]
    other = archive.read(heaps / "heap-foam-extension.nc")
    assert other.attrs["t_stop"] == pytest.approx(heap.attrs["t_stop"], rel=0.04)
    assert other["h"].values[-1, 0] == pytest.approx(heap["h"].values[-1, 0], rel=0.08)
    log = root / "case" / "log.pimpleFoam"
    before = (log.stat().st_mtime_ns, log.stat().st_size)
    second = in_process("run", "scene.toml", "--np", "1", cwd=tmp_path)
    assert second.returncode == 0, second.stderr[-3000:]
    assert (log.stat().st_mtime_ns, log.stat().st_size) == before  # no OpenFOAM the second time
    assert "| solve: pimpleFoam |" in folder.summary.read_text()
