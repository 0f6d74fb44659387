"""The package as a user installs it: `pip install .` (a wheel, not editable) into a fresh
venv, run from a folder that is not the checkout. Its curlnav finds the built harness and
firmware through CURLNAV_BUILD (or says how to build them) and runs a twin."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    root = tmp_path_factory.mktemp("pkg")
    wheels = root / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if build.returncode != 0 and "Could not find a version that satisfies" in build.stderr:
        pytest.skip(f"no package index to build the wheel with: {build.stderr[-200:]}")
    assert build.returncode == 0, build.stderr
    wheel = next(wheels.glob("curlnav-*.whl"))
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)],
        check=True,
        timeout=300,
    )
    # the dependencies are this venv's (already installed from PyPI); curlnav is the wheel's
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    (Path(site) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = root / "elsewhere"
    work.mkdir()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "CURLNAV_BUILD", "CURLNAV_VUNO", "CURLNAV_FIRMWARE")
    }
    return venv / "bin" / "curlnav", py, work, env, wheel


def test_the_wheel_holds_the_package_and_its_data(installed):
    curlnav, py, work, env, wheel = installed
    where = subprocess.run(
        [
            str(py),
            "-c",
            "import curlnav, importlib.metadata as m; "
            "print(curlnav.__file__); print(curlnav.__version__); "
            "print(m.version('curlnav'))",
        ],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        check=True,
    ).stdout.split()
    assert str(REPO) not in where[0] and "site-packages" in where[0]
    assert where[1] == where[2] == wheel.name.split("-")[1]  # one version number
    listed = subprocess.run(
        [str(curlnav), "sim", "--list"], capture_output=True, text=True, cwd=work, env=env, timeout=120
    )
    assert listed.returncode == 0 and "paper-sparse" in listed.stdout


def test_without_a_build_it_says_how_to_build_one(installed):
    curlnav, _, work, env, _ = installed
    proc = subprocess.run(
        [str(curlnav), "vuno", "--max-time", "0.2"], capture_output=True, text=True, cwd=work, env=env, timeout=120
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "make vuno firmware" in proc.stderr and "CURLNAV_BUILD" in proc.stderr
    assert "lib/python" not in proc.stderr  # no path made up from the install folder


def test_the_installed_twin_runs_with_the_build_folder_given(installed, firmware):
    curlnav, _, work, env, _ = installed
    env = {**env, "CURLNAV_BUILD": str(REPO / "build")}
    proc = subprocess.run(
        [str(curlnav), "twin", "single-obstacle", "--max-time", "3", "--out", "twin"],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=300,
    )
    assert proc.returncode in (0, 1), proc.stdout + proc.stderr  # 1: stopped before the goal
    assert "single-obstacle (twin):" in proc.stdout
    assert (work / "twin" / "result.json").is_file() and (work / "twin" / "run.mcap").is_file()
    cal = subprocess.run(
        [str(curlnav), "calibrate", "--vuno", "--dry-run", "--quiet", "--out", "cal"],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=300,
    )
    assert cal.returncode == 0, cal.stdout + cal.stderr
    assert (work / "cal" / "calibration.toml").is_file()
