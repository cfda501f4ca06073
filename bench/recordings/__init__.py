"""Rerun recordings (rerun: the writer, its entity tree and blueprint; run, table2, navigation:
what each command records) and the benchmark of the recorder itself (size_benchmark)."""
