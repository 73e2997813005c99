"""Cold and warm kernel build times: the fountain's fused pass built in a fresh
process with an empty cache (cold), then again in a second process (warm:
pyopencl's binary cache skips the compile).

    python bench/build_times.py [--repeats 3] [--scene FILE] [--precision float32]

A thin wrapper: the measurement lives in streamsim/bench/build_times.py, which
``streamsim bench throughput`` also uses.
"""


from streamsim.bench.build_times import main

if __name__ == "__main__":
    main()
