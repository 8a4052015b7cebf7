"""numba's JIT cache: NUMBA_CACHE_DIR, and a package installed where nothing can be written."""

import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from phongref.runtime import jit_cache

SCENE = Path(__file__).parent / "fixtures" / "vectors" / "seed_phong.toml"


def test_numba_cache_dir_is_used_when_writable(tmp_path, monkeypatch):
    monkeypatch.setenv(jit_cache.ENV, str(tmp_path / "jit"))
    assert jit_cache.numba_cache_dir() == tmp_path / "jit"
    assert jit_cache.ensure_cache_dir() == tmp_path / "jit"


def test_private_temp_folder_is_not_shared(tmp_path, monkeypatch):
    monkeypatch.setattr(jit_cache.tempfile, "tempdir", str(tmp_path))
    mine = jit_cache._private_temp_dir()
    assert mine == tmp_path / f"phongref-numba-{os.getuid()}"
    assert mine.stat().st_mode & 0o777 == 0o700
    mine.chmod(0o777)  # as if another user had made it for everyone
    other = jit_cache._private_temp_dir()
    assert other != mine and other.parent == tmp_path and other.stat().st_mode & 0o777 == 0o700


def install_copy(dest: Path) -> Path:
    """The package's files laid out as an installation (phongref/ with cpu_ref, gpu, shaders inside)."""
    import phongref

    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    root = dest / "phongref"
    shutil.copytree(Path(phongref.__file__).parent, root, ignore=skip)
    for sub in ("runtime", "cpu_ref", "gpu", "shaders"):  # mapped in from the checkout's folders, or already there
        source = Path(importlib.import_module(f"phongref.{sub}").__file__).parent
        if not (root / sub).exists():
            shutil.copytree(source, root / sub, ignore=skip)
    return dest


def read_only(folder: Path, command: list[str]) -> list[str]:
    """``command`` run with ``folder`` read-only: a read-only bind mount for root (whom
    permissions do not stop), the write bits removed for anyone else."""
    if os.geteuid() == 0:
        mount = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"'
        return ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", mount, str(folder), *command]
    for path in [folder, *folder.rglob("*")]:
        path.chmod(path.stat().st_mode & ~0o222)
    return command


CHILD = """
import os, sys
from pathlib import Path
from phongref import cli
import phongref.cpu_ref
assert Path(phongref.cpu_ref.__file__).is_relative_to(sys.argv[1]), phongref.cpu_ref.__file__
status = cli.main(["render", sys.argv[2], "-o", sys.argv[3], "--size", "48x48", "--backend", "cpu"])
print(os.environ.get("NUMBA_CACHE_DIR"))
sys.exit(status)
"""


def test_a_read_only_install_renders_and_caches_in_a_private_folder(tmp_path):
    site = install_copy(tmp_path / "site")
    temp = tmp_path / "tmp"
    temp.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_", "PYTHON"))}
    # No writable source folder, home or user cache folder: numba alone has no cache locator here.
    env.update(PYTHONPATH=str(site), HOME=str(site), TMPDIR=str(temp))
    command = [sys.executable, "-P", "-c", CHILD, str(site), str(SCENE), str(out / "frame.exr")]
    proc = subprocess.run(read_only(site, command), capture_output=True, text=True, env=env, timeout=600)
    if os.geteuid() != 0:
        for path in [site, *site.rglob("*")]:
            path.chmod(path.stat().st_mode | 0o200)  # so that tmp_path can be removed
    assert proc.returncode == 0, proc.stderr
    cache = temp / f"phongref-numba-{os.getuid()}"
    assert proc.stdout.strip() == str(cache)
    assert (out / "frame.exr").stat().st_size > 0
    assert list(cache.rglob("*.nbi")), "the kernels were cached in the private folder"
    assert not list(site.rglob("*.nbi")) and not list(site.rglob("__pycache__"))


@pytest.mark.parametrize("writable_cache", [True, False])
def test_ensure_cache_dir_sets_the_variable_only_when_needed(tmp_path, monkeypatch, writable_cache):
    monkeypatch.delenv(jit_cache.ENV, raising=False)
    monkeypatch.setattr(jit_cache, "numba_cache_dir", lambda: tmp_path / "found" if writable_cache else None)
    monkeypatch.setattr(jit_cache.tempfile, "tempdir", str(tmp_path))
    import numba.core.config as config

    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)
    folder = jit_cache.ensure_cache_dir()
    if writable_cache:
        assert folder == tmp_path / "found" and jit_cache.ENV not in os.environ
    else:
        assert folder == tmp_path / f"phongref-numba-{os.getuid()}"
        assert os.environ[jit_cache.ENV] == str(folder) == config.CACHE_DIR


def read_only_env(site: Path, temp: Path) -> dict[str, str]:
    """A user with no home and no cache folder, running a read-only install."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_", "PYTHON"))}
    env.update(PYTHONPATH=str(site), HOME="/nonexistent", TMPDIR=str(temp))
    return env


def run_read_only(site: Path, temp: Path, child: str, *args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-P", "-c", child, str(site), *args]
    try:
        return subprocess.run(read_only(site, command), capture_output=True, text=True,
                              env=read_only_env(site, temp), timeout=600)
    finally:
        if os.geteuid() != 0:
            for path in [site, *site.rglob("*")]:
                path.chmod(path.stat().st_mode | 0o200)


HELP_CHILD = """
import sys
from pathlib import Path
from phongref import cli
assert Path(cli.__file__).is_relative_to(sys.argv[1]), cli.__file__
for argv in (["--help"], ["render", "--help"], ["check", "--help"], ["--version"]):
    assert cli.main(argv) == 0, argv
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("numba", "numpy", "moderngl") or m.endswith("jit_cache"))
print("loaded:", loaded)
"""


def test_help_in_a_read_only_install_without_a_home_loads_no_numba_and_writes_nothing(tmp_path):
    site = install_copy(tmp_path / "site")
    temp = tmp_path / "tmp"
    temp.mkdir()
    proc = run_read_only(site, temp, HELP_CHILD)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert "usage: phongref" in proc.stdout and proc.stdout.strip().endswith("loaded: []")
    assert not list(temp.iterdir()) and not list(site.rglob("__pycache__"))


UNCACHED_CHILD = """
import os, sys, tempfile
tempfile.tempdir = os.path.join(sys.argv[2], "missing")  # no temporary folder can be written either
from phongref import cli
status = cli.main(["render", sys.argv[3], "-o", sys.argv[4], "--size", "32x32", "--backend", "cpu"])
print("cache:", os.environ.get("NUMBA_CACHE_DIR"))
sys.exit(status)
"""


def test_with_nothing_writable_the_kernels_run_uncached(tmp_path):
    site = install_copy(tmp_path / "site")
    temp = tmp_path / "tmp"
    temp.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    proc = run_read_only(site, temp, UNCACHED_CHILD, str(temp), str(SCENE), str(out / "frame.png"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "cache: None" and "Traceback" not in proc.stderr
    assert (out / "frame.png").stat().st_size > 0
    assert not list(site.rglob("*.nbi")) and not list(temp.iterdir())


def test_run_uncached_leaves_other_packages_caching(monkeypatch):
    from numba.core.dispatcher import Dispatcher

    calls = []  # the modules whose kernels numba was asked to cache
    monkeypatch.setattr(Dispatcher, "enable_caching", lambda self: calls.append(self.py_func.__module__))
    jit_cache.run_uncached()  # monkeypatch puts numba's own method back afterwards

    class Kernel:
        def __init__(self, module):
            self.py_func = type("F", (), {"__module__": module})

    Dispatcher.enable_caching(Kernel("phongref.cpu_ref.raster"))
    Dispatcher.enable_caching(Kernel("someone_else"))
    assert calls == ["someone_else"]


KERNEL_MODULE = """
import numba


@numba.njit(cache=True)
def triple(x):
    return 3 * x
"""

SHIPPED_CHILD = """
import sys
from pathlib import Path
from phongref.runtime import jit_cache
jit_cache.load()
folder, shipped = Path(sys.argv[1]), Path(sys.argv[2])
sys.path.insert(0, str(folder))
print("seeded", jit_cache.seed_cache(shipped, jit_cache.kernel_cache_path(folder / "kernels.py")))
import kernels
assert kernels.triple(14) == 42
print("hits", sum(kernels.triple.stats.cache_hits.values()), "misses", sum(kernels.triple.stats.cache_misses.values()))
"""


def _shipped_run(folder: Path, shipped: Path, cache: Path) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    proc = subprocess.run([sys.executable, "-P", "-c", SHIPPED_CHILD, str(folder), str(shipped)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def _ship(tmp_path: Path) -> Path:
    """A kernel compiled in a build folder, and numba's files for it gathered as a package ships them."""
    build = tmp_path / "build"
    build.mkdir()
    (build / "kernels.py").write_text(KERNEL_MODULE)
    cache = tmp_path / "build-cache"
    assert _shipped_run(build, tmp_path / "none", cache) == ["seeded", "0", "hits", "0", "misses", "1"]  # compiled
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    for path in cache.rglob("kernels.*.nb[ic]"):
        shutil.copyfile(path, shipped / path.name)
    return shipped


def test_shipped_kernels_load_in_another_folder_without_compiling(tmp_path):
    shipped = _ship(tmp_path)
    installed = tmp_path / "site" / "elsewhere"
    installed.mkdir(parents=True)
    shutil.copyfile(tmp_path / "build" / "kernels.py", installed / "kernels.py")  # the same source, another path
    assert _shipped_run(installed, shipped, tmp_path / "fresh") == ["seeded", "1", "hits", "1", "misses", "0"]


def test_shipped_kernels_of_other_sources_are_compiled_afresh(tmp_path):
    shipped = _ship(tmp_path)
    installed = tmp_path / "site"
    installed.mkdir()
    (installed / "kernels.py").write_text(KERNEL_MODULE.replace("3 * x", "x * 3"))  # changed since the build
    assert _shipped_run(installed, shipped, tmp_path / "fresh") == ["seeded", "1", "hits", "0", "misses", "1"]


def test_seeding_leaves_an_index_numba_already_has(tmp_path):
    shipped, target = tmp_path / "shipped", tmp_path / "target"
    shipped.mkdir(), target.mkdir()
    for name in ("raster.f-10.py311.nbi", "raster.f-10.py311.1.nbc", "raster.g-20.py311.nbi", "raster.g-20.py311.1.nbc"):
        (shipped / name).write_text("shipped")
    (target / "raster.f-10.py311.nbi").write_text("numba's own")
    assert jit_cache.seed_cache(shipped, target) == 1
    assert (target / "raster.f-10.py311.nbi").read_text() == "numba's own"
    assert not (target / "raster.f-10.py311.1.nbc").exists()
    assert (target / "raster.g-20.py311.nbi").read_text() == (target / "raster.g-20.py311.1.nbc").read_text() == "shipped"
    assert jit_cache.seed_cache(shipped, target) == 0 and jit_cache.seed_cache(tmp_path / "none", target) == 0


def test_the_kernels_are_cached_where_seeding_puts_them():
    from phongref.cpu_ref import raster

    jit_cache.load()
    assert Path(raster.rasterize.stats.cache_path) == jit_cache.kernel_cache_path()


GPU_ONLY_CHILD = """
import sys
from phongref import api, cli
scene = api.load_scene(sys.argv[1])
if sys.argv[2] == "api":
    image = api.render(scene, sys.argv[3], size=(32, 32))
    assert image.coverage.any()
else:
    assert cli.main(["render", sys.argv[1], "--backend", sys.argv[3], "--size", "32x32", "-o", sys.argv[4]]) == 0
print(sorted({m.split(".")[0] for m in sys.modules} & {"numba", "llvmlite"}))
"""


@pytest.mark.parametrize("backend, loaded", [("gpu", "[]"), ("cpu", "['llvmlite', 'numba']")])
@pytest.mark.parametrize("via", ["api", "cli"])
def test_rendering_on_the_gpu_loads_no_numba(tmp_path, via, backend, loaded):
    proc = subprocess.run([sys.executable, "-P", "-c", GPU_ONLY_CHILD, str(SCENE), via, backend,
                           str(tmp_path / "frame.exr")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == loaded


def test_a_kernel_defined_before_numba_loads_calls_the_kernels_of_its_module():
    from phongref.cpu_ref import raster

    assert raster.rasterize.py_func.__name__ == "rasterize"  # the Python function, before and after loading
    numba = jit_cache.load()
    assert isinstance(raster.rasterize, numba.core.dispatcher.Dispatcher)  # the module's name is the dispatcher
    assert raster.numba is numba and jit_cache.numba is numba
