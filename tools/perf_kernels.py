"""Where a Warp CPU kernel spends its time, line by line of its Python source (Linux ``perf``).

``tools/bench_engine.py --profile`` says which launch costs; this says which lines inside it. It runs a
``tools/bench_engine.py`` case under ``perf record`` (the ``cpu-clock`` software event: it works in a VM without
hardware counters) with Warp's CPU kernels compiled with line tables (``-debug-info-kind=line-tables-only``
appended to ``warp.config.cpu_compiler_flags``: the same code, a separate kernel cache entry), logs where each
kernel's entry point was loaded, and maps every sample inside a kernel to the line of the kernel's Python source
it came from (the generated C++ names each statement's Python line; ``addr2line -i`` gives the inlined chain).
Two tables per kernel: by ``@wp.func`` (the innermost frame in the kernel's source) and by line of the kernel
body (the outermost one, a call to a ``@wp.func`` counted at its call).

    python tools/perf_kernels.py -- --cases clumps --settle 0.3 --steps 600
    python tools/perf_kernels.py --top 40 --kernel body_forces -- --cases repose --fruit 400 --profile

Samples land on the instruction after the one that stalls (a load that misses the cache shows as the line
after it, or on its ``wp::load``): read a hot line together with its neighbours. Needs ``perf``, ``addr2line``
and ``objdump`` (Debian: linux-perf, binutils); the project does not.
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

DRIVER = r'''
import ctypes, json, runpy, sys
import warp as wp
wp.config.cpu_compiler_flags = (wp.config.cpu_compiler_flags or "-march=native") + " -debug-info-kind=line-tables-only"
from warp._src import context
hooks_out, bench = sys.argv[1], sys.argv[2]
original = context.ModuleExec.get_kernel_hooks
seen = {}
def logged(self, kernel):
    hooks = original(self, kernel)
    name = self.get_kernel_mangled_name(kernel)
    if name not in seen and hooks.forward:
        seen[name] = {"address": ctypes.cast(hooks.forward, ctypes.c_void_p).value, "object": self.binary_path,
                      "source": getattr(kernel.adj, "filename", None)}
        with open(hooks_out, "w") as f:
            json.dump(seen, f)
    return hooks
context.ModuleExec.get_kernel_hooks = logged
sys.argv = [bench] + sys.argv[3:]
runpy.run_path(bench, run_name="__main__")
'''


def function_size(obj: str, symbol: str) -> int:
    """Size [bytes] of ``symbol`` in the object file ``obj`` (``objdump -t``)."""
    for line in subprocess.run(["objdump", "-t", obj], capture_output=True, text=True, check=True).stdout.splitlines():
        fields = line.split()
        if fields and fields[-1] == symbol:
            return int(fields[-2], 16)
    raise SystemExit(f"{symbol} not in {obj}")


def source_lines(cpp: Path) -> tuple[list, list]:
    """Per line of the generated C++: the Python line it implements (``<L n>``) and the C++ function it is in."""
    label, func = [None], [None]
    line_no = name = None
    for text in cpp.read_text().splitlines():
        m = re.match(r"^(?:static |inline )*(?:CUDA_CALLABLE )?[\w:<>, ]+?\s+(\w+)\(", text)
        if m and not text.startswith(" "):
            name, line_no = m.group(1), None
        m = re.search(r"<L (\d+)>", text)
        if m:
            line_no = int(m.group(1))
        label.append(line_no)
        func.append(name)
    return label, func


def attribute(ips: list[int], start: int, obj: str, cpp: Path) -> tuple[collections.Counter, collections.Counter]:
    """Samples at ``ips`` of a kernel loaded at ``start`` -> counts by (function, Python line) innermost, and by
    Python line of the kernel body."""
    offsets = collections.Counter(ip - start for ip in ips)
    order = sorted(offsets)
    out = subprocess.run(["addr2line", "-a", "-i", "-e", obj, "-j", ".ltext"] + [hex(a) for a in order],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    chains, current = {}, None
    for line in out:
        if line.startswith("0x"):
            current = int(line, 16)
            chains[current] = []
        elif current is not None and ".cpp:" in line:
            number = line.rsplit(":", 1)[-1].split(" ")[0]
            if number.isdigit():
                chains[current].append(int(number))
    label, func = source_lines(cpp)
    inner, body = collections.Counter(), collections.Counter()
    for offset, lines in chains.items():
        count = offsets[offset]
        if not lines:
            inner[("?", None)] += count
            continue
        inner[(func[lines[0]], label[lines[0]])] += count
        kernel_lines = [ln for ln in lines if func[ln] and func[ln].endswith("cpu_kernel_forward")]
        body[label[kernel_lines[-1]] if kernel_lines else None] += count
    return inner, body


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--") if "--" in argv else len(argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--top", type=int, default=25, help="lines per table")
    parser.add_argument("--kernel", default=None, help="only kernels whose name contains this")
    parser.add_argument("--frequency", type=int, default=2000, help="samples per second")
    args = parser.parse_args(argv[:split])
    bench_args = argv[split + 1:]
    work = Path(tempfile.mkdtemp(prefix="perf_kernels_"))
    (work / "driver.py").write_text(DRIVER)
    hooks_path, data = work / "hooks.json", work / "perf.data"
    subprocess.run(["perf", "record", "-e", "cpu-clock", "-F", str(args.frequency), "-o", str(data), sys.executable,
                    str(work / "driver.py"), str(hooks_path), str(ROOT / "tools" / "bench_engine.py"), *bench_args],
                   check=True)
    script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip"], capture_output=True, text=True,
                            check=True).stdout.split()
    ips = [int(x, 16) for x in script]
    print(f"{len(ips)} samples; working files in {work}")
    for name, hook in json.loads(hooks_path.read_text()).items():
        if args.kernel and args.kernel not in name:
            continue
        obj = hook["object"]
        start = hook["address"]
        size = function_size(obj, f"{name}_cpu_forward")
        inside = [ip for ip in ips if start <= ip < start + size]
        if not inside:
            continue
        cpp = next(Path(obj).parent.glob("*.cpp"))
        inner, body = attribute(inside, start, obj, cpp)
        n = len(inside)
        print(f"\n## {name}: {n} samples, {100 * n / len(ips):.1f} % of all")
        print("by @wp.func (innermost frame in the kernel's source), Python line:")
        for (func, line), c in inner.most_common(args.top):
            print(f"  {100 * c / n:5.1f} %  {func} L{line}")
        print("by line of the kernel body (calls counted where they are made):")
        text = Path(hook["source"]).read_text().splitlines() if hook.get("source") else []
        for line, c in body.most_common(args.top):
            shown = text[line - 1].strip()[:100] if line and line <= len(text) else ""
            print(f"  {100 * c / n:5.1f} %  L{line}  {shown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
