"""The loops: ``loop`` (the CPU closed loop), ``sweep`` (batched sweeps on MJX or MuJoCo),
``ray_sweep`` (a sweep's shards as Ray tasks), ``programs`` (compiled programs kept across
processes), ``observer`` and ``controller`` (the MPC in a real loop), ``robustness`` (the
controller behind a camera, on a mismatched plant)."""
