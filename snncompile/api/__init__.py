"""The program: every command of the CLI as a documented function (cli.py only parses
arguments and prints what these return).

    from snncompile import api
    table = api.evaluate("examples/policies/snn_c10.zip", episodes=20)   # torch, closed loop
    api.compile_file("examples/policies/snn_c10.zip", "c10.snn", "loihi2")
    sim = api.simulate("c10.snn", episodes=20, verify=True)              # chip model + check
    report = api.verify("c10.snn", obs)                                  # numpy-int, chip, c

| command | function | module |
|---|---|---|
| train | `train` | api/training.py |
| eval | `evaluate` (`make_controller`, `fly`) | api/flying.py |
| simulate | `simulate`, `simulate_inputs` | api/flying.py |
| compile | `compile_file` (`compile_graph` on arrays) | api/compiling.py |
| verify, check, run | `verify`, `check`, `run_file` | api/checking.py |
| emit-c, mcu, lava, nir | `emit_c`, `mcu`, `lava`, `nir_export`, `nir_import` | api/exporting.py |
| demo, sweep, frontier, bench | `demo`, `sweep`, `frontier`, `bench` | api/studies.py |
| show | `load_graph`, then `graph.text()` | pipeline.py |

The building blocks (load_graph, file_kind, task_of, compile_graph, verify_backends,
run_graph, chip_cost, result_cost, ...) live in snncompile.pipeline and are re-exported here.
Errors are SnnCompileError with one line naming the file, node, value or parameter (options
spelt as the CLI spells them, e.g. --window).
"""

from snncompile.api.checking import check, default_backends, run_file, verify
from snncompile.api.compiling import compile_file
from snncompile.api.exporting import emit_c, lava, mcu, nir_export, nir_import
from snncompile.api.flying import (
    Lockstep,
    evaluate,
    fly,
    make_controller,
    simulate,
    simulate_inputs,
)
from snncompile.api.studies import bench, demo, frontier, sweep
from snncompile.api.training import train
from snncompile.arrays import load_array
from snncompile.pipeline import (
    EXTENSIONS,
    VERIFY_BACKENDS,
    check_provenance,
    checked_task,
    chip_cost,
    compile_graph,
    exported_flight,
    file_kind,
    float_reference,
    load_graph,
    report_path,
    result_cost,
    run_graph,
    task_of,
    verify_backends,
    write_pair,
)

__all__ = ["EXTENSIONS", "VERIFY_BACKENDS", "Lockstep", "bench", "check", "check_provenance",
           "checked_task", "chip_cost", "compile_file", "compile_graph", "default_backends",
           "demo", "emit_c", "evaluate", "exported_flight", "file_kind", "float_reference",
           "fly", "frontier", "lava", "load_array", "load_graph", "make_controller", "mcu",
           "nir_export", "nir_import", "report_path", "result_cost", "run_file", "run_graph",
           "simulate", "simulate_inputs", "sweep", "task_of", "train", "verify",
           "verify_backends", "write_pair"]
