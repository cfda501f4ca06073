"""The `vslam-bench` command line: `bench.cli.main` is the launcher (parser, error boundary),
`bench.cli.options` the options several commands share, and each other module one command
(its options, the call into an experiment, what it prints)."""
