"""What a small command imports: a quiet closed loop (compute, write, no summary shown)
loads none of the heavy libraries it does not use (docs/performance.md, "Start-up and
cache hits"), and its summary, when shown, comes from DuckDB."""

import subprocess
import sys

HEAVY = ("duckdb", "torch", "matplotlib", "scipy")


def _modules_after(tmp_path, *args) -> set[str]:
    code = ("import sys\nfrom wmbench.cli import main\n"
            f"sys.argv = ['wmbench', '--store', {str(tmp_path / 'store')!r}, *{list(args)!r}]\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            f"print('MODULES:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    line = next(x for x in out.stdout.splitlines() if x.startswith("MODULES:"))
    return set(filter(None, line.removeprefix("MODULES:").split(",")))


def test_a_quiet_closed_loop_imports_no_heavy_library(tmp_path):
    args = ("closedloop", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2")
    assert _modules_after(tmp_path, *args, "-q") == set()
    assert _modules_after(tmp_path, *args, "-q") == set()  # and on a cache hit
    assert _modules_after(tmp_path, *args) == {"duckdb"}  # the shown summary is SQL
