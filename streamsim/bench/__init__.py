"""The benchmarks behind ``streamsim bench`` (bench/README.md).

    streamsim bench throughput   particle-steps/s and GB/s of the fountain pipeline on
                                 OpenCL against numpy and the STREAM triad; the skip check
    streamsim bench accuracy     run time against error on problems with exact solutions
    streamsim bench stress       long runs, float32 vs float64, Kahan, extreme magnitudes,
                                 coincident particles, dt past the stability limits, NaN

Each writes its tables and plots atomically into ``--out`` (default out/bench) and
prints Markdown; ``--quick`` sizes it to seconds (what tests/test_bench.py runs).
"""
