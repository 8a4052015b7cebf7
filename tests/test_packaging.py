"""phongref installed next to a user's own code: one top-level package, nothing shadowed.

The wheel is built from this checkout and installed into a fresh virtual
environment; a user project with its own ``gpu.py``, ``cpu_ref.py`` and
``shaders/`` package runs the README's pytest example and a notebook-style
script, with the project folder first on ``sys.path`` as pytest and python
put it there.
"""

import importlib.resources
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

import phongref
from tolerances import GPU_AGREEMENT_TOL

CHECKOUT = Path(__file__).resolve().parent.parent


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_DISABLE_PLUGIN_AUTOLOAD"}
    env.pop("PYTHONPATH", None)
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(CHECKOUT)],
                   check=True, env=_env(), capture_output=True)
    (path,) = out.glob("phongref-*.whl")
    return path


def test_the_wheel_holds_one_top_level_package_and_its_shaders(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"phongref", f"phongref-{phongref.__version__}.dist-info"}
    for shader in ("lighting.glsl", "phong.vert", "phong.frag", "gouraud.vert", "gouraud.frag", "flat.vert",
                   "flat.frag"):
        assert f"phongref/shaders/{shader}" in names
    assert "phongref/py.typed" in names
    for init in (CHECKOUT / "phongref").glob("*/__init__.py"):  # every subpackage of phongref/ is listed in pyproject
        assert f"phongref/{init.parent.name}/__init__.py" in names
    entry_points = zipfile.ZipFile(wheel).read(f"phongref-{phongref.__version__}.dist-info/entry_points.txt")
    assert b"phongref = phongref.pytest_plugin" in entry_points and b"phongref = phongref.cli:main" in entry_points


def test_the_wheel_holds_the_html_reports_page(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    templates = sorted(p.name for p in (CHECKOUT / "phongref" / "validate" / "templates").iterdir())
    assert templates == ["report.css", "report.html", "report.js"]
    for name in templates:  # validate/report.py reads them as package data
        assert f"phongref/validate/templates/{name}" in names


def test_installed_in_a_fresh_environment_it_adds_only_phongref(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                    "--no-index", str(wheel)], check=True, env=_env(), capture_output=True)
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               capture_output=True, text=True, check=True).stdout.strip())
    assert sorted(p.name for p in site.iterdir()) == ["phongref", f"phongref-{phongref.__version__}.dist-info"]
    # The lazy top level imports without its dependencies; the shaders are package data.
    code = ("import importlib.resources, phongref; print(phongref.__version__, "
            "importlib.resources.files('phongref.shaders').joinpath('lighting.glsl').is_file())")
    out = subprocess.run([str(python), "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert out.stdout.split() == [phongref.__version__, "True"]


# A user project whose own modules would break any import of them.
TRAP = "raise ImportError('the user project\\'s own {} was imported')\n"

README_TEST = '''
# tests/test_shading.py -- paths are relative to this file
def test_my_phong_shader_matches_the_reference(phongref):
    phongref.check("scenes/seed.toml", frag="shaders/my_phong.frag",
                   image={"width": 128, "height": 128})

def test_gouraud_image_is_unchanged(phongref):
    phongref.check("scenes/seed.toml", shading={"model": "gouraud"}, reference="references")
'''

NOTEBOOK = '''
import phongref

scene = phongref.load_scene("tests/scenes/seed.toml", image={"width": 96, "height": 96})
gpu = phongref.render(scene, "gpu")
cpu = phongref.render(scene, "cpu")
result = phongref.compare(gpu, cpu)
print(result.passed, result.covered, f"{result.max_abs:.1e}")
'''


@pytest.fixture
def user_project(tmp_path) -> Path:
    project = tmp_path / "project"
    (project / "shaders").mkdir(parents=True)
    (project / "gpu.py").write_text(TRAP.format("gpu.py"))
    (project / "cpu_ref.py").write_text(TRAP.format("cpu_ref.py"))
    (project / "shaders" / "__init__.py").write_text(TRAP.format("shaders package"))
    (project / "shaders" / "phong.vert").write_text("not GLSL\n")
    (project / "shaders" / "phong.frag").write_text("not GLSL\n")
    tests = project / "tests"
    (tests / "shaders").mkdir(parents=True)
    (tests / "scenes").mkdir()
    (tests / "references").mkdir()
    (tests / "test_shading.py").write_text(textwrap.dedent(README_TEST))
    builtin = importlib.resources.files("phongref.shaders").joinpath("phong.frag").read_text()
    (tests / "shaders" / "my_phong.frag").write_text(builtin)
    (tests / "shaders" / "phong.frag").write_text("not GLSL either\n")
    (tests / "scenes" / "seed.toml").write_text("# the seed's scene: every default\n")
    (project / "notebook.py").write_text(NOTEBOOK)
    return project


def _pytest(project: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", *args],
                          cwd=project, capture_output=True, text=True, env=_env())


def test_the_readme_pytest_example_passes_in_a_project_with_its_own_gpu_py_and_shaders(user_project):
    first = _pytest(user_project)
    assert first.returncode == 1, first.stdout + first.stderr
    assert "1 failed, 1 passed" in first.stdout and "seed.gouraud.perspective.phong.512x512.exr: missing" in first.stdout
    update = _pytest(user_project, "--phongref-update")
    assert update.returncode == 0, update.stdout + update.stderr
    assert "stored reference(s) written" in update.stdout
    again = _pytest(user_project)
    assert again.returncode == 0 and "2 passed" in again.stdout, again.stdout + again.stderr


def test_a_notebook_style_script_renders_and_compares_through_import_phongref_alone(user_project):
    out = subprocess.run([sys.executable, "notebook.py"], cwd=user_project, capture_output=True, text=True,
                         env=_env())
    assert out.returncode == 0, out.stderr
    passed, covered, max_abs = out.stdout.split()
    assert passed == "True" and int(covered) > 0 and float(max_abs) < GPU_AGREEMENT_TOL


def test_the_plugin_entry_point_resolves_inside_phongref():
    from importlib.metadata import entry_points

    (plugin,) = [e for e in entry_points(group="pytest11") if e.name == "phongref"]
    assert plugin.value == "phongref.pytest_plugin"
    assert Path(plugin.load().__file__).resolve().is_relative_to(Path(phongref.__file__).resolve().parent)
