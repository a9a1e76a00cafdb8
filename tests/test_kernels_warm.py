"""``vehicle.kernels.warm_up`` covers every compiled kernel (a fresh clone compiles nothing mid-run)
and the launcher's fork server never outlives a launch."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# run in a fresh interpreter with an EMPTY numba cache (a fresh clone): with a warm cache numba
# loads a caller with its callees inlined and the callees' dispatchers record no signature
_PROBE = textwrap.dedent("""
    import importlib, json, pkgutil, sys
    from pathlib import Path
    from numba.core.registry import CPUDispatcher
    import vehicle.kernels as K
    from config.scenario import builtin_scenario, load_scenario

    def dispatchers():
        out = {}
        for m in pkgutil.iter_modules(K.__path__):
            mod = importlib.import_module("vehicle.kernels." + m.name)
            for n, v in vars(mod).items():
                if isinstance(v, CPUDispatcher) and v.py_func.__module__ == mod.__name__:
                    out[m.name + "." + n] = v
        return out

    K.warm_up()
    ds = dispatchers()
    missing = sorted(k for k, d in ds.items()
                     if not d.signatures and d.targetoptions.get("inline") != "always")
    before = {k: len(d.signatures) for k, d in ds.items()}
    # a short in-process run of the two-vehicle scenario: it must need no signature warm_up lacks
    text = Path(builtin_scenario("sim1")).read_text().replace("t_max_s = 1200.0", "t_max_s = 30.0")
    short = Path(sys.argv[1]) / "short.toml"
    short.write_text(text)
    from world.runtime.inprocess import run_inprocess
    run_inprocess(load_scenario(short), Path(sys.argv[1]) / "run")
    new = sorted(k for k, d in ds.items() if len(d.signatures) > before[k])
    print(json.dumps({"n": len(ds), "missing": missing, "new_at_run_time": new,
                      "sigs": {k: [str(s) for s in d.signatures[before[k]:]] for k in new}}))
""")


@pytest.mark.unit
@pytest.mark.slow
def test_warm_up_compiles_every_kernel_with_the_run_time_types(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), AUVFLEET_KERNELS="numba",
               PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["n"] > 40                               # the probe did find the kernels
    assert res["missing"] == [], f"kernels warm_up() does not compile: {res['missing']}"
    assert res["new_at_run_time"] == [], f"signatures compiled mid-run: {res['sigs']}"


@pytest.mark.unit
def test_warm_up_is_a_no_op_for_the_numpy_backend():
    from vehicle import kernels
    prev = kernels.set_backend("numpy")
    try:
        assert kernels.warm_up() == 0.0
    finally:
        kernels.set_backend(prev)


@pytest.mark.unit
def test_fork_server_close_kills_a_server_that_never_got_ready():
    """A server still warming up (a cold cache compiling) does not read its stdin: close() must
    still end it, so a failed launch leaves no server behind."""
    from world.runtime.forkserver import ForkServer
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True)
    server = ForkServer(proc)
    assert not server.wait_ready(0.2)
    server.close(timeout_s=0.5)
    assert proc.poll() is not None
