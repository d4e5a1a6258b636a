"""The contract of a neuron kind (snncompile.ir.neurons.NeuronKind), checked when the kind is
registered, so that a kind breaking it is refused by name with the reason before any consumer
meets it (a consumer finding out later would only turn itself off, for every graph).

What every consumer reads of an entry:
- its ops: frozen dataclasses marked as neurons, the integer one integer; both keep the
  membrane in state "v" and the spikes in "s" (the traces read them); the integer op has a
  per-neuron `threshold` array, a `reset` and `v_bits`; the float op a `threshold` and a
  `reset` (fields or class attributes);
- its integer op's reset timing and comparison are ones the quantizer knows;
- its C steps: each call formats with the names the emitters give it (the op's scalar fields,
  {n}, {reset}; the float step also {reset_timing} and {inclusive}), and the integer step's
  fields are annotated int (the chip kernel passes its int fields, in field order); an
  integer op's per-neuron arrays are the C's int32 arrays <field>_{n} (thr_{n}: threshold);
- its C steps compile alone, each in a unit of its own with the runtime header
  (snn_fixedpoint.h), as the emitted C and the chip kernel declare the arrays they read: once
  per template text and compiler (the verdict cached), the compiler's first error the reason.
  Without a C compiler this last check is left to the C consumers, which say so themselves.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from dataclasses import fields, is_dataclass
from pathlib import Path

from snncompile.cbuild import cache_dir, compiler, first_error
from snncompile.ir.op_base import COMPARES, RESET_TIMINGS

# the C runtime the templates call into (the C backend's, which the chip kernel includes too)
RUNTIME = Path(__file__).resolve().parents[1] / "backends" / "c" / "runtime"
CHECK_FLAGS = ["-fsyntax-only", "-std=gnu11", "-Wall", "-Werror"]


def violation(kind) -> str | None:
    """Why `kind` breaks the contract, in one line, or None."""
    for check in (_ops, _state, _int_semantics, _placeholders, _compiles):
        reason = check(kind)
        if reason:
            return reason
    return None


def _ops(kind) -> str | None:
    for role, op in (("float_op", kind.float_op), ("int_op", kind.int_op)):
        if not (is_dataclass(op) and op.__dataclass_params__.frozen):
            return f"its {role} {op.__name__} is not a frozen dataclass"
        if not op.traits.neurons:
            return f"its {role} {op.__name__} is not marked as neurons (traits.neurons)"
    if not kind.int_op.traits.integer:
        return f"its int_op {kind.int_op.__name__} is not integer (traits.integer)"
    named = {f.name: f.type for f in fields(kind.int_op)}
    lacking = [n for n in ("threshold", "reset", "v_bits") if not _has(kind.int_op, n)]
    if lacking:
        return f"its int_op {kind.int_op.__name__} has no {', '.join(lacking)}"
    if "ndarray" not in str(named.get("threshold", "")):
        return f"its int_op {kind.int_op.__name__}'s threshold is not a per-neuron array"
    lacking = [n for n in ("threshold", "reset") if not _has(kind.float_op, n)]
    if lacking:
        return f"its float_op {kind.float_op.__name__} has no {', '.join(lacking)}"
    return None


def _has(op_type, name: str) -> bool:
    return name in {f.name for f in fields(op_type)} or hasattr(op_type, name)


def _state(kind) -> str | None:
    for op in (kind.float_op, kind.int_op):
        lacking = [s for s in ("v", "s") if s not in op.traits.state]
        if lacking:
            return f"{op.__name__} keeps no state {', '.join(map(repr, lacking))} (the " \
                "membrane 'v' and the spikes 's' are what the traces read)"
    return None


def _int_semantics(kind) -> str | None:
    if kind.int_reset_timing not in RESET_TIMINGS:
        return f"int_reset_timing {kind.int_reset_timing!r} is not one of {RESET_TIMINGS}"
    if kind.int_compare not in COMPARES:
        return f"int_compare {kind.int_compare!r} is not one of {COMPARES}"
    return None


def _scalars(op_type) -> dict:
    """The fields an emitter formats into a C call: not arrays, not strings."""
    return {f.name: str(f.type) for f in fields(op_type)
            if "ndarray" not in str(f.type) and str(f.type) != "str"}


def _placeholders(kind) -> str | None:
    scalars = _scalars(kind.int_op)
    try:
        _int_call(kind)
        _float_call(kind)
    except (KeyError, IndexError, ValueError) as err:
        return f"a C step names {err}, which its op has no scalar field of"
    wide = [n for n, t in scalars.items() if "{" + n + "}" in kind.c_int.call and t != "int"]
    if wide:
        return f"its integer C step reads {', '.join(wide)}, not annotated int (the chip " \
            "kernel passes int fields only)"
    return None


def _int_call(kind) -> str:
    return kind.c_int.call.format(n="X", reset="0",
                                  **{name: "1" for name in _scalars(kind.int_op)})


def _float_call(kind) -> str:
    return kind.c_float.call.format(n="X", reset="0", reset_timing="0", inclusive="0",
                                    **{name: "1.0f" for name in _scalars(kind.float_op)})


_INT_UNIT = """\
#include <stdint.h>
#include "snn_fixedpoint.h"
{definition}
int snn_check_int_step(int64_t current) {{
    int32_t mem_X[1] = {{0}};
    const uint8_t spk_X[1] = {{0}};
    const int32_t thr_X[1] = {{64}};
{state}    const int i = 0;
    (void)current; (void)mem_X; (void)spk_X; (void)thr_X;
    return (int)({call});
}}
"""
_FLOAT_UNIT = """\
#include <stdint.h>
#include "snn_fixedpoint.h"
{definition}
int snn_check_float_step(float current) {{
    float mem_X[1] = {{0}};
    const uint8_t spk_X[1] = {{0}};
{state}    const int i = 0;
    (void)current; (void)mem_X; (void)spk_X;
    return (int)({call});
}}
"""


def _units(kind) -> list[tuple[str, str]]:
    """(which step, its C unit) for the integer and the float step."""
    def state(ctype: str, names) -> str:
        return "".join(f"    {ctype} {name}_X[1] = {{0}};\n    (void){name}_X;\n"
                       for name in names)

    arrays = [f.name for f in fields(kind.int_op)  # per-neuron fields: name_{n}[i] in the C
              if "ndarray" in str(f.type) and f.name != "threshold"]
    return [("integer", _INT_UNIT.format(definition=kind.c_int.definition,
                                         state=state("int32_t", (*kind.c_int.state, *arrays)),
                                         call=_int_call(kind))),
            ("float", _FLOAT_UNIT.format(definition=kind.c_float.definition,
                                         state=state("float", kind.c_float.state),
                                         call=_float_call(kind)))]


# a unit that compiles wherever the checks can be trusted: if it does not (no C library
# headers, a compiler that warns on the runtime header), the machine is at fault, not a kind
_REFERENCE_UNIT = '#include <stdint.h>\n#include "snn_fixedpoint.h"\nint snn_check(void) ' \
    '{ return 0; }\n'
COMPILE_SECONDS = 60


def _compiles(kind) -> str | None:
    cc = compiler()
    if cc is None or _verdict(cc, _REFERENCE_UNIT, keep_failure=False):
        return None  # nothing to check with: the C consumers say why themselves
    for which, unit in _units(kind):
        reason = _verdict(cc, unit)
        if reason:
            return f"its {which} C step does not compile alone: {reason}"
    return None


def _verdict(cc: str, unit: str, keep_failure: bool = True) -> str:
    """The compiler's first error on `unit` ("" when it compiles, or when the compiler cannot
    run or takes over COMPILE_SECONDS: nothing checked), cached by content where it can be
    (a failure only with keep_failure: the reference unit's is the machine's, not lasting)."""
    header = (RUNTIME / "snn_fixedpoint.h").read_text()
    key = hashlib.sha256("\0".join([cc, *CHECK_FLAGS, header, unit]).encode()).hexdigest()
    marker = cache_dir() / "kind-checks" / key[:24]
    try:
        if marker.exists():
            return marker.read_text()
    except OSError:  # an unreadable cache: checked afresh
        pass
    try:
        done = subprocess.run([cc, *CHECK_FLAGS, f"-I{RUNTIME}", "-x", "c", "-"], input=unit,
                              capture_output=True, text=True, check=False,
                              timeout=COMPILE_SECONDS)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    reason = "" if done.returncode == 0 else (first_error(done.stderr) or "failed")
    if reason and not keep_failure:
        return reason
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        partial = marker.with_name(f"{marker.name}.{os.getpid()}")
        partial.write_text(reason)
        os.replace(partial, marker)  # a verdict is never half-written
    except OSError:  # no writable cache: checked again next time
        pass
    return reason
