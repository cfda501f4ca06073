"""The experiments: each computes and returns a typed result (table2, sweep, navigation, the
light filter, front-end and planning evaluations, the performance benchmarks); reports and
recordings present them, the command line calls both."""
