"""The C backend: emit C99 for a graph (emit.py), build it on the host and run it through
ctypes (host.py), cross-compile and run it on an emulated Cortex-M7 (mcu.py)."""
