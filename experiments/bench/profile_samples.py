"""Where the CPU's time goes inside the CGT traversal kernel: a sampling profile.

Dr.Jit's kernel history times whole kernels; it cannot say what inside the traversal
kernel the time goes to. This script samples the instruction pointer while a child
process traces frames in a loop (``perf record -e cpu-clock``: a software clock, so it
also works where the CPU's counters are not exposed), copies the JIT-compiled machine
code out of the child (``gdb``: Dr.Jit keeps it in anonymous memory, which ``perf``
cannot read) and disassembles it (``objdump``). It reports

* the samples by kind of instruction (``KINDS``): loads from the grid and the particle
  records (and the instruction after each, on which a core that waits for the load's
  data is sampled), gather plumbing (lane addresses moved out of vector registers, loaded
  values into them), register spills and fills (stack loads and stores), float
  arithmetic, masks and blends (SIMD control flow: compares, selects, mask tests,
  branches), and integer and other instructions;
* the hottest instructions.

(The samples are not split by loop: the kernel's code interleaves its loops' blocks, and
charging samples to loops would need the kernel's control-flow graph.)

Needs ``perf``, ``gdb`` and ``objdump`` (Debian: linux-perf, gdb, binutils) and the right
to attach to a child process; without them it says which is missing and writes nothing.

    python -m experiments.bench.profile_samples [--scene uniform cylinder jp8] [--seconds S]

Writes paper_tables/profile_samples.{json,md}.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from bisect import bisect_right
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..lib import common

TOOLS = ("perf", "gdb", "objdump")
SAMPLE_HZ = 4000
_INSTRUCTION = re.compile(r"^\s*([0-9a-f]+):\t([0-9a-f ]+)\t(\S+)\s*(.*)$")
KINDS = ("load from the grid or records, or waiting on one",
         "gather plumbing: lane addresses out of vectors, loaded values into them",
         "register spill or fill", "float arithmetic", "mask, blend, compare or branch",
         "integer and other")  # fmt: skip


@dataclass
class Instruction:
    address: int
    mnemonic: str
    operands: str

    @property
    def text(self) -> str:
        return f"{self.mnemonic} {self.operands}".strip()

    def memory_operand(self) -> str | None:
        """The instruction's memory operand (``disp(base,index,scale)``), if any."""
        m = re.search(r"-?(0x[0-9a-f]+)?\(%[a-z0-9]+(,%[a-z0-9]+)?(,\d)?\)", self.operands)
        return m.group(0) if m else None


def parse_disassembly(text: str) -> list[Instruction]:
    """objdump's listing as instructions (continuation lines of long encodings skipped)."""
    out = []
    for line in text.splitlines():
        m = _INSTRUCTION.match(line)
        if m:
            out.append(Instruction(int(m.group(1), 16), m.group(3), m.group(4).strip()))
    return out


_FLOAT = re.compile(r"^v?(add|sub|mul|div|sqrt|rsqrt|rcp|fmadd|fmsub|fnmadd|fnmsub|min|max|"
                    r"round|and|or|xor|andn)[a-z0-9]*(ps|pd|ss|sd)$")  # fmt: skip
_PLUMBING = re.compile(r"^(vmovq|vmovd|vpextr[bwdq]|vextract[if]128|vinsert[if]128|vpinsr[bwdq]|"
                       r"vinsertps|vp?unpck[a-z]+|vperm[a-z0-9]*|vshufp[sd]|vpshuf[a-z]+|"
                       r"vp?broadcast[a-z0-9]+|vmovlhps|vmovhlps|vpmov[sz]x[a-z]+)$")  # fmt: skip
_CONTROL = re.compile(r"^(j[a-z]+|v?blendv?p[sd]|vpblendv?b|vpblendd|v?cmp[a-z]*|vpcmp[a-z]+|"
                      r"v?movmskp[sd]|vpmovmskb|v?ptest|vtestp[sd]|test|cmp|set[a-z]+|"
                      r"cmov[a-z]+|vpack[a-z]+|kmov[a-z]+)$")  # fmt: skip


def kind(ins: Instruction, previous: Instruction | None) -> int:
    """The index in KINDS of what a sample on ``ins`` is charged to."""

    def grid_load(i: Instruction | None) -> bool:
        mem = i.memory_operand() if i else None
        return bool(mem) and "%rsp" not in mem and "%rip" not in mem and not _stores(i)

    mem = ins.memory_operand()
    if grid_load(ins) or grid_load(previous):
        return 0
    if mem and "%rsp" in mem:
        return 2
    if _PLUMBING.match(ins.mnemonic):
        return 1
    if _FLOAT.match(ins.mnemonic):
        return 3
    if _CONTROL.match(ins.mnemonic):
        return 4
    return 5


def _stores(ins: Instruction) -> bool:
    """Whether the memory operand is the destination (AT&T: the last operand)."""
    mem = ins.memory_operand()
    return bool(mem) and ins.operands.endswith(mem) and not ins.mnemonic.startswith("vinsert")


def charge(code: list[Instruction], samples: Counter) -> tuple[Counter, list[float]]:
    """Samples per instruction (each at the instruction at or before its address) and per
    kind."""
    addresses = [ins.address for ins in code]
    per_instruction: Counter = Counter()
    for ip, n in samples.items():
        k = bisect_right(addresses, ip) - 1
        if k >= 0:
            per_instruction[k] += n
    kinds = [0.0] * len(KINDS)
    for k, n in per_instruction.items():
        kinds[kind(code[k], code[k - 1] if k else None)] += n
    return per_instruction, kinds


def child(scene: str, seconds: float, ready: Path) -> None:
    """Trace frames of ``scene`` for ``seconds`` (the process the parent samples)."""
    import drjit as dr

    from cgt_drjit.grid import SphereCenterGrid
    from cgt_drjit.render import Settings, trace

    from . import bench_traversal as bt

    ps, cam = bt.uniform_scene() if scene == "uniform" else bt.analog_scene(scene, 1.0, 1024)
    grid = SphereCenterGrid.build(ps)
    settings = Settings()  # the default traversal, in its ray order
    rays = cam.generate_rays("tile", settings.ray_tile, settings.unroll,
                             packet_rays=settings.packet**2)  # fmt: skip
    dr.eval(rays.o, rays.d, rays.valid)

    def frame() -> None:
        hits = trace(grid, rays.o, rays.d, rays.valid, settings)
        dr.eval(hits.t, hits.ids)
        dr.sync_thread()

    for _ in range(3):  # compile and record before the parent starts sampling
        frame()
    ready.write_text(str(os.getpid()))
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        frame()


def _run(cmd: list[str]) -> str:
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def sample(scene: str, seconds: float, work: Path) -> dict:
    """Profile a child tracing ``scene``: its samples and the JIT code they fell in."""
    ready = work / "ready"
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments.bench.profile_samples", "--child", scene,
         "--seconds", str(seconds + 60), "--ready", str(ready)],
        cwd=common.ROOT, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        while not ready.exists():
            if proc.poll() is not None:
                raise RuntimeError("profile_samples: the child process ended before tracing")
            time.sleep(0.5)
        pid = int(ready.read_text())
        data = work / "perf.data"
        _run(["perf", "record", "-e", "cpu-clock", "-F", str(SAMPLE_HZ), "-p", str(pid),
              "-o", str(data), "--", "sleep", str(seconds)])  # fmt: skip
        script = _run(["perf", "script", "-i", str(data), "-F", "ip,dso"])
        maps = Path(f"/proc/{pid}/maps").read_text()
        ips = Counter()
        elsewhere: Counter = Counter()
        for line in script.splitlines():
            parts = line.split()
            if len(parts) < 2:
                continue
            dso = parts[1].strip("()")
            if dso.startswith("/tmp/perf-") or dso in ("[unknown]", "//anon"):
                ips[int(parts[0], 16)] += 1
            else:
                elsewhere[Path(dso).name] += 1
        region = _jit_region(maps, ips)
        blob = work / "jit.bin"
        _run(["gdb", "-p", str(pid), "-batch", "-ex",
              f"dump memory {blob} {region[0]:#x} {region[1]:#x}"])  # fmt: skip
        listing = _run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64",
                        f"--adjust-vma={region[0]:#x}", str(blob)])  # fmt: skip
    finally:
        proc.kill()
        proc.wait()
    inside = Counter({ip: n for ip, n in ips.items() if region[0] <= ip < region[1]})
    return {"jit": inside, "elsewhere": elsewhere, "listing": listing,
            "other_jit": sum(ips.values()) - sum(inside.values())}  # fmt: skip


def _jit_region(maps: str, ips: Counter) -> tuple[int, int]:
    """The anonymous executable mapping that holds the most samples."""
    best, best_n = None, -1
    for line in maps.splitlines():
        fields = line.split()
        if len(fields) < 5 or "x" not in fields[1] or len(fields) > 5:
            continue  # executable, anonymous (no path)
        lo, hi = (int(v, 16) for v in fields[0].split("-"))
        n = sum(c for ip, c in ips.items() if lo <= ip < hi)
        if n > best_n:
            best, best_n = (lo, hi), n
    if best is None or best_n <= 0:
        raise RuntimeError("profile_samples: no samples fell in JIT-compiled code")
    return best


def report(scene: str, seconds: float, got: dict) -> dict:
    code = parse_disassembly(got["listing"])
    per_instruction, kinds = charge(code, got["jit"])
    jit_total = sum(got["jit"].values())
    total = jit_total + got["other_jit"] + sum(got["elsewhere"].values())
    hottest = [{"address": f"{code[k].address:#x}", "instruction": code[k].text,
                "share": n / jit_total} for k, n in per_instruction.most_common(12)]  # fmt: skip
    return {"scene": scene, "seconds": seconds, "samples": total, "jit_samples": jit_total,
            "jit_share": jit_total / total,
            "kinds": {name: n / jit_total for name, n in zip(KINDS, kinds, strict=True)},
            "hottest": hottest,
            "elsewhere": dict(got["elsewhere"].most_common(6))}  # fmt: skip


def markdown(results: list[dict], info: dict) -> str:
    """One section: the kinds table with a column per scene, then each scene's hottest."""
    kinds = common.markdown_table(
        ["samples on", *(r["scene"] for r in results)],
        [[name, *(f"{100 * r['kinds'][name]:.1f} %" for r in results)] for name in KINDS],
    )
    lines = [
        "# Where the traversal kernel's time goes (sampled)", "",
        common.machine_markdown(info), "",
        "Scenes: the traversal benchmark's, 1024x1024, CGT default mapping (2x2 rays "
        "unrolled in a lane), frozen frames traced in a loop by a child process; the "
        f"instruction pointer sampled (perf, cpu-clock, {SAMPLE_HZ} Hz) for "
        f"{results[0]['seconds']:.0f} s each: "
        + "; ".join(f"{r['scene']} {r['samples']:,} samples, {100 * r['jit_share']:.1f} % "
                    "in the JIT-compiled kernels" for r in results)
        + ". Shares below are of the samples in those kernels.", "",
        "## By kind of instruction", "",
        "A load from the grid or the records (not the stack) gets its own samples and "
        "those of the instruction after it, where a core waiting for the data is sampled; "
        "gather plumbing moves each lane's address out of a vector register and the loaded "
        "values into one (x86 without AVX-512 has no fast gather here); spills and fills "
        "are loads and stores on the stack (the registers the kernel ran out of); masks "
        "and blends are the SIMD form of the traversal's control flow.", "",
        kinds, "",
    ]  # fmt: skip
    for r in results:
        hot = common.markdown_table(
            ["instruction", "address", "samples"],
            [[f"`{h['instruction']}`", h["address"], f"{100 * h['share']:.2f} %"]
             for h in r["hottest"]],
        )  # fmt: skip
        lines += [f"## Hottest instructions: {r['scene']}", "", hot, ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", nargs="+", default=["uniform", "cylinder", "jp8"],
                        choices=("uniform", "cylinder", "jp8"))  # fmt: skip
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--ready", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.seconds, Path(args.ready))
        return
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if missing:
        sys.exit(f"profile_samples: needs {', '.join(missing)} (not found on PATH)")
    results = []
    for scene in args.scene:
        with tempfile.TemporaryDirectory() as tmp:
            got = sample(scene, args.seconds, Path(tmp))
        results.append(report(scene, args.seconds, got))
    info = common.machine_info()
    common.write_json(common.TABLES / "profile_samples.json", {"machine": info, "scenes": results})
    md = markdown(results, info)
    (common.TABLES / "profile_samples.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
