"""Packaging: the wheel holds every module of src/vibrobowl and kernels/ as vibrobowl.kernels."""

import subprocess
import sys
import zipfile

from helpers import ROOT


def test_kernels_import_as_a_subpackage():
    import vibrobowl.kernels

    assert vibrobowl.kernels.__name__ == "vibrobowl.kernels"


def test_wheel_contains_all_modules(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(tmp_path),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("vibrobowl-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {
        f"vibrobowl/{p.relative_to(ROOT / 'src' / 'vibrobowl').as_posix()}"
        for p in (ROOT / "src" / "vibrobowl").rglob("*.py")
    }
    expected |= {f"vibrobowl/kernels/{p.name}" for p in (ROOT / "kernels").glob("*.py")}
    assert expected <= names, sorted(expected - names)
    assert any(n.endswith("entry_points.txt") for n in names)
