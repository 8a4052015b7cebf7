"""#include: bounded (depth, count, size), and read only from the folders it may come from."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from phongref.runtime import limits
from phongref.runtime.errors import InputError
from phongref.gpu import programs

SCENE = Path(__file__).parent / "fixtures" / "vectors" / "seed_phong.toml"
FRAG_BODY = "out vec4 frag_color;\nvoid main() { frag_color = vec4(1.0); }\n"


def stage(folder: Path, first_include: str, **files: str) -> Path:
    """A fragment stage in ``folder`` including ``first_include``, and the files given (name: text)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    path = folder / "main.frag"
    path.write_text(f'#version 330 core\n#include "{first_include}"\n{FRAG_BODY}')
    return path


def expand(path: Path) -> programs.Source:
    return programs.expand(programs.user_file(path), ())


def chain(n: int) -> dict[str, str]:
    """c0.glsl includes c1.glsl ... c(n-1).glsl includes cn.glsl: n + 1 files, n includes deep below c0."""
    files = {f"c{i}.glsl": f'#include "c{i + 1}.glsl"\n' for i in range(n)}
    files[f"c{n}.glsl"] = "// the end\n"
    return files


def doubling(levels: int) -> dict[str, str]:
    """f_i includes f_(i+1) twice: 2^levels copies of the last file."""
    files = {f"f{i}.glsl": f'#include "f{i + 1}.glsl"\n#include "f{i + 1}.glsl"\n' for i in range(levels)}
    files[f"f{levels}.glsl"] = "// leaf\n"
    return files


def refused_on_the_command_line(frag: Path, *extra: str) -> str:
    """Run ``phongref render --backend gpu --frag`` in a process; it must exit 2 with one line."""
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "render", str(SCENE), "--backend", "gpu",
                           "--size", "16x16", "--frag", str(frag), "-o", str(frag.parent / "o.png"), *extra],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert not (frag.parent / "o.png").exists()
    return proc.stderr


def test_a_chain_as_deep_as_the_limit_expands(tmp_path):
    source = expand(stage(tmp_path, "c0.glsl", **chain(limits.MAX_INCLUDE_DEPTH - 1)))
    assert "// the end" in source.text and len(source.files) == limits.MAX_INCLUDE_DEPTH + 1


def test_a_chain_one_deeper_than_the_limit_is_refused(tmp_path):
    with pytest.raises(InputError, match=f"includes nest more than {limits.MAX_INCLUDE_DEPTH} deep"):
        expand(stage(tmp_path, "c0.glsl", **chain(limits.MAX_INCLUDE_DEPTH)))


def test_a_chain_of_1200_includes_is_one_line_and_exit_2(tmp_path):
    err = refused_on_the_command_line(stage(tmp_path, "c0.glsl", **chain(1200)))
    assert f"includes nest more than {limits.MAX_INCLUDE_DEPTH} deep" in err


def test_doubling_includes_up_to_the_count_limit_expand(tmp_path):
    source = expand(stage(tmp_path, "f0.glsl", **doubling(6)))  # 2 + 4 + ... + 64 = 126 includes
    assert source.text.count("// leaf") == 64


def test_doubling_includes_past_the_count_limit_are_refused(tmp_path):
    # 12 levels would be 8190 includes; it stops at the 257th.
    with pytest.raises(InputError, match=f"more than {limits.MAX_INCLUDES} #includes in one stage"):
        expand(stage(tmp_path, "f0.glsl", **doubling(12)))


def test_doubling_includes_24_levels_deep_are_one_line_and_exit_2(tmp_path):
    err = refused_on_the_command_line(stage(tmp_path, "f0.glsl", **doubling(24)))
    assert "f15.glsl:1: error: #include \"f16.glsl\": includes nest more than" in err


def test_includes_expanding_past_the_size_limit_are_refused(tmp_path):
    big = "// " + "x" * (limits.MAX_FILE_BYTES["shader file"] - 10) + "\n"
    files = {"a.glsl": '#include "big.glsl"\n' * 5, "big.glsl": big}  # 5 MiB expanded, each file under 1 MiB
    with pytest.raises(InputError, match=f"expands to more than {limits.MAX_EXPANDED_BYTES // limits.MiB} MiB"):
        expand(stage(tmp_path, "a.glsl", **files))
    files["a.glsl"] = '#include "big.glsl"\n' * 3
    assert expand(stage(tmp_path, "a.glsl", **files)).text.count("xxxx\n") == 3


def test_an_include_file_over_the_size_limit_is_refused(tmp_path):
    big = "// " + "x" * limits.MAX_FILE_BYTES["shader file"] + "\n"
    with pytest.raises(InputError, match="big.glsl: cannot read shader file: larger than the 1 MiB"):
        expand(stage(tmp_path, "big.glsl", **{"big.glsl": big}))


@pytest.mark.parametrize("name", ["../../../../../../etc/passwd", "/etc/passwd", "../secret/lib.glsl"])
def test_an_include_leading_out_of_its_folders_is_refused_without_quoting_it(tmp_path, name):
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "lib.glsl").write_text("root:*:secret line\n")
    with pytest.raises(InputError) as info:
        expand(stage(tmp_path / "mine", name))
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'mine' / 'main.frag'}:2: error: #include \"{name}\" leads outside")
    assert "root:" not in message and "secret line" not in message


def test_a_link_out_of_the_folder_is_refused(tmp_path):
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "lib.glsl").write_text("// not yours\n")
    (tmp_path / "mine").mkdir()
    os.symlink(tmp_path / "secret" / "lib.glsl", tmp_path / "mine" / "lib.glsl")
    with pytest.raises(InputError, match="leads outside"):
        expand(stage(tmp_path / "mine", "lib.glsl"))


def test_a_folder_named_on_the_include_path_may_be_included_from(tmp_path, monkeypatch):
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "lib.glsl").write_text("// shared code\n")
    monkeypatch.setenv(limits.INCLUDE_PATH_ENV, str(tmp_path / "shared"))
    assert "// shared code" in expand(stage(tmp_path / "mine", "lib.glsl")).text
    assert "// shared code" in expand(stage(tmp_path / "mine", "../shared/lib.glsl")).text


def test_subfolders_of_the_stage_folder_and_the_built_ins_may_be_included(tmp_path):
    files = {"lib/a.glsl": '#include "lib/b.glsl"\n#include "lighting.glsl"\n', "lib/b.glsl": "// b\n"}
    text = expand(stage(tmp_path, "lib/a.glsl", **files)).text
    assert "// b" in text and "vec3 intensity(" in text


def test_include_dir_on_the_command_line_reaches_the_include(tmp_path):
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "lib.glsl").write_text("// shared code\n")
    frag = stage(tmp_path / "mine", "lib.glsl")
    assert 'cannot find #include "lib.glsl"' in refused_on_the_command_line(frag)
    proc = subprocess.run([sys.executable, "-P", "-m", "phongref.cli", "render", str(SCENE), "--backend", "gpu",
                           "--size", "16x16", "--frag", str(frag), "--include-dir", str(tmp_path / "shared"),
                           "-o", str(tmp_path / "o.png")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "o.png").stat().st_size > 0


def test_a_fifo_as_an_include_or_a_stage_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "pipe.frag")
    refused_on_the_command_line(tmp_path / "pipe.frag")
    (tmp_path / "inc").mkdir()
    os.mkfifo(tmp_path / "inc" / "pipe.glsl")
    err = refused_on_the_command_line(stage(tmp_path / "inc", "pipe.glsl"))
    assert "cannot find #include \"pipe.glsl\"" in err


def test_a_file_including_itself_through_another_is_refused(tmp_path):
    files = {"a.glsl": '#include "b.glsl"\n', "b.glsl": '// back to a\n#include "a.glsl"\n'}
    with pytest.raises(InputError, match=r'b.glsl:2: error: #include "a.glsl" includes itself$'):
        expand(stage(tmp_path, "a.glsl", **files))


def test_a_file_included_twice_on_two_paths_is_not_recursion(tmp_path):
    files = {"a.glsl": '#include "b.glsl"\n#include "c.glsl"\n', "b.glsl": '#include "d.glsl"\n',
             "c.glsl": '#include "d.glsl"\n', "d.glsl": "// shared\n"}
    assert expand(stage(tmp_path, "a.glsl", **files)).text.count("// shared") == 2
