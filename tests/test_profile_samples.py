"""The sampling profile's listing parser and its kinds of instruction (no profiler needed)."""

from __future__ import annotations

from collections import Counter

from experiments.bench.profile_samples import KINDS, charge, kind, parse_disassembly

LISTING = """
/tmp/jit.bin:     file format binary

Disassembly of section .data:

00007f0000000000 <.data>:
    7f0000000000:\tc5 f8 28 10          \tvmovaps (%rax),%xmm2
    7f0000000004:\tc4 e1 f9 7e c0       \tvmovq  %xmm0,%rax
    7f0000000009:\tc5 fc 10 8c 24 50 01 \tvmovups 0x150(%rsp),%ymm1
    7f0000000010:\t00 00
    7f0000000012:\tc5 d4 59 ac 24 b0 08 \tvmulps %ymm5,%ymm4,%ymm5
    7f0000000019:\tc4 e3 65 4a ea 50    \tvblendvps %ymm5,%ymm2,%ymm3,%ymm5
    7f000000001f:\tc5 fc 11 94 24 90 09 \tvmovups %ymm2,0x990(%rsp)
    7f0000000026:\tc4 e3 7d 39 c1 01    \tvextracti128 $0x1,%ymm0,%xmm1
    7f000000002c:\t0f 84 7e fc ff ff    \tje     0x7f0000000000
    7f0000000032:\t48 83 c0 01          \tadd    $0x1,%rax
"""


def test_listing_parses_instructions_and_skips_continuations():
    code = parse_disassembly(LISTING)
    assert [c.address & 0xFF for c in code] == [0x00, 0x04, 0x09, 0x12, 0x19, 0x1F, 0x26,
                                                0x2C, 0x32]  # fmt: skip
    assert code[0].mnemonic == "vmovaps" and code[0].memory_operand() == "(%rax)"
    assert code[2].memory_operand() == "0x150(%rsp)"


def test_kinds_of_instruction():
    code = parse_disassembly(LISTING)
    kinds = [KINDS[kind(c, code[k - 1] if k else None)] for k, c in enumerate(code)]
    assert kinds[0].startswith("load")  # a load from the records
    assert kinds[1].startswith("load")  # the instruction after it: waiting for the data
    assert kinds[2].startswith("register spill")  # a fill from the stack
    assert kinds[3].startswith("float")
    assert kinds[4].startswith("mask")
    assert kinds[5].startswith("register spill")  # a spill to the stack
    assert kinds[6].startswith("gather plumbing")
    assert kinds[7].startswith("mask")  # a branch
    assert kinds[8].startswith("integer")


def test_samples_are_charged_to_the_instruction_at_or_before_them():
    code = parse_disassembly(LISTING)
    samples = Counter({0x7F0000000000: 3, 0x7F0000000002: 1, 0x7F0000000013: 2})
    per_instruction, kinds = charge(code, samples)
    assert per_instruction == Counter({0: 4, 3: 2})
    assert kinds[0] == 4 and kinds[KINDS.index("float arithmetic")] == 2
    assert sum(kinds) == 6
