# Benchmarks: built with the project, run by bench/run (not by ctest).
