"""Packaging: the installed command works from any directory and finds its data."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def test_data_folders_are_reachable_as_package_resources():
    profiles = resources.files("rigctl") / "firmware_profiles"
    assert any(p.name.endswith(".toml") for p in profiles.iterdir())
    assert (resources.files("rigctl") / "sim").is_dir()


def installed_rigctl() -> str | None:
    """The console script of the environment running the tests, if rigctl is installed there.

    Only next to this Python: a ``rigctl`` elsewhere on PATH may be Hamlib's radio-control
    program of the same name (Debian's libhamlib-utils installs /usr/bin/rigctl).
    """
    candidate = Path(sys.executable).parent / "rigctl"
    return str(candidate) if candidate.exists() else None


@pytest.mark.skipif(installed_rigctl() is None, reason="rigctl is not pip-installed in this environment")
def test_console_script_runs_from_another_directory(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run(
        [installed_rigctl(), "plan", str(ROOT / "examples" / "moves" / "pan_sweep.toml"), "--json"],
        capture_output=True, text=True, cwd=tmp_path, env=env,
    )
    assert r.returncode == 0, r.stderr
    assert '"duration_s": 8.0' in r.stdout
    # and the installed package (not the checkout) finds its data files
    code = "from importlib import resources; import rigctl; " \
           "print(rigctl.__file__); print(sum(1 for _ in (resources.files('rigctl') / 'firmware_profiles').iterdir()))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    where, count = r.stdout.split()
    assert int(count) >= 6


def test_readme_quick_start_has_the_ci_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "<!-- ci: test command -->" in readme and "ci: test command" in ci
    assert os.access(ROOT / ".ci" / "run", os.X_OK)


@pytest.mark.skipif(installed_rigctl() is None, reason="rigctl is not pip-installed in this environment")
def test_installed_demo_runs_from_another_directory(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([installed_rigctl(), "demo"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "repeatability" in r.stdout
    assert (tmp_path / "rigctl-demo" / "demo.png").stat().st_size > 10_000


@pytest.mark.skipif(installed_rigctl() is None, reason="rigctl is not pip-installed in this environment")
def test_installed_twin_finds_its_models_and_answers(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = (
        "import dynamixel_sdk as sdk, rigctl\n"
        "from rigctl.transport.sdk_port import URLPortHandler\n"
        "p = URLPortHandler('rigsim://'); p.openPort(); p.setBaudRate(1000000)\n"
        "from importlib import resources\n"
        "assert (resources.files('rigctl') / 'web' / 'trackball.html').is_file()\n"
        "print(rigctl.__file__, sdk.PacketHandler(2.0).ping(p, 1)[0])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    where, model = r.stdout.split()
    assert model == "1020"
    assert "site-packages" in where  # the wheel, not the checkout
