"""tools/native_profile.py: a py-spy --native raw profile split into the libraries' work and the glue."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = [sys.executable, str(ROOT / "tools" / "native_profile.py")]

_LOOP = "main (cli.py:10);_loop (forceskills/skills/executor.py:480)"
_WRITE = _LOOP + ";write (forceskills/sim/mujoco_plant.py:295)"
# each line: a stack (root first, leaf last) and its sample count, as py-spy writes them
RAW = "\n".join([
    _WRITE + ";mj_step (mujoco/_functions.cpython-311-x86_64-linux-gnu.so);mj_step (mujoco/libmujoco.so.3.2.0) 50",
    # MuJoCo's own memset is MuJoCo's time
    _WRITE + ";mj_step (mujoco/libmujoco.so.3.2.0);__memset_avx2 (libc.so.6) 10",
    # the binding's own code is glue
    _WRITE + ";mj_step (mujoco/_functions.cpython-311-x86_64-linux-gnu.so) 5",
    # a numba kernel: an address without a library, at the leaf
    _WRITE + ";0x7efd0d1ba063 (?) 8",
    # numba's dispatcher unboxing an argument: an address above a NumPy leaf is glue
    _WRITE + ";0x7efd0d1ba069 (?);PyArray_MultiplyList "
    "(numpy/_core/_multiarray_umath.cpython-311-x86_64-linux-gnu.so) 7",
    _LOOP + ";step (forceskills/control/controller.py:500) 2",
    # DAQP's frames carry its sources' names, not its library's: its daqp_ functions and what they call
    _LOOP + ";step (forceskills/control/controller.py:530);PyCFuncPtr_call (_ctypes.c:4201);"
    "daqp_update_ldp (utils.c:346);update_LDL_add (factorization.c:20) 5",
    # ctypes' own marshalling is glue
    _LOOP + ";step (forceskills/control/controller.py:530);PyCFuncPtr_call (_ctypes.c:4201) 5",
    _LOOP + ";step (forceskills/control/controller.py:510);update (ruckig.cpython-311-x86_64-linux-gnu.so) 6",
    _LOOP + ";step (forceskills/control/controller.py:520);ufunc_generic_fastcall "
    "(numpy/_core/_multiarray_umath.cpython-311-x86_64-linux-gnu.so) 2",
    # outside the root: not counted
    "main (cli.py:10);import_module (importlib/__init__.py:90) 100",
    "",
])


def _run(tmp_path: Path, text: str, *args: str) -> subprocess.CompletedProcess[str]:
    path = tmp_path / "run.raw"
    path.write_text(text)
    return subprocess.run([*TOOL, str(path), *args], capture_output=True, text=True, timeout=60)


def test_the_samples_under_the_root_split_into_the_libraries_work_and_the_glue(tmp_path: Path) -> None:
    out = _run(tmp_path, RAW, "--root", "_loop", "--part", "write", "--part", "step")
    assert out.returncode == 0, out.stderr
    # 100 samples under the root; work: MuJoCo 50 + 10, the kernel 8, Ruckig 6, DAQP 5 = 79
    assert "100 samples under _loop; the libraries' own work 79.0 %, glue 21.0 %" in out.stdout
    assert "| daqp | 5.0 % | DAQP (QP) |" in out.stdout
    assert "| libmujoco.so | 60.0 % | MuJoCo (physics) |" in out.stdout
    assert "| _functions | 5.0 % | glue |" in out.stdout
    assert "| <jit> | 8.0 % | numba kernels" in out.stdout
    assert "| _multiarray_umath | 9.0 % | glue |" in out.stdout
    assert "| python (interpreter) | 2.0 % | glue |" in out.stdout
    assert "| _ctypes.c:4201 | 5.0 % | glue |" in out.stdout
    # write: 80 samples, of which MuJoCo's 60 and the kernel's 8; step: 20, of which Ruckig's 6 and DAQP's 5
    assert "| write | 80.0 % | 68.0 % |" in out.stdout
    assert "| step | 20.0 % | 11.0 % |" in out.stdout


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path) -> None:
    none = _run(tmp_path, RAW, "--root", "no_such_function")
    assert none.returncode == 2 and none.stderr.count("\n") == 1 and "no sample under" in none.stderr
    garbled = _run(tmp_path, _LOOP + " many\n")
    assert garbled.returncode == 2 and garbled.stderr.count("\n") == 1 and "no sample count" in garbled.stderr
    missing = subprocess.run([*TOOL, str(tmp_path / "none.raw")], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
