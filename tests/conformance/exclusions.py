"""Which backend skips which conformance cases, and why (mirrored in docs/ARCHITECTURE.md).

Keys are (backend, case kind) with kind "float", "integer" or "int8-ann"; a backend absent
here runs every case. A new backend joins the suite by registering in snncompile.backends and,
only where it cannot run a kind of graph by design, adding a line here with the reason.
"""

EXCLUDED = {
    ("numpy-int", "float"): "numpy-int executes integer graphs only; it refuses float graphs by "
                            "design (use numpy or numpy-f32)",
    ("chip", "float"): "the chip runs integer graphs; float graphs are refused (compile with "
                        "--target loihi1 or loihi2)",
    ("chip", "int8-ann"): "the chip runs spiking integer graphs; int8 ANNs are for the MCU "
                           "targets (cortex-m7)",
}
